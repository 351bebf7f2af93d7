"""Checks of the places armtrack writes to, made before any work so that a run never ends in
a traceback with half of its files written.

* A folder must be creatable and writable: every existing part of its path is a folder, and
  a probe file (or folder) can really be created there and removed again. The probe is the
  only reliable test: permission bits do not tell about read-only mounts, ``/proc`` or
  ``/sys``, and ``root`` passes every permission check.
* A file to be written must not be a symbolic link: writing through a link, dangling or not,
  would create or replace a file outside the output folder. armtrack refuses it even with
  ``--force``/``overwrite=True``.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

from armtrack.errors import ConfigError, OverwriteError

_PROBE = ".armtrack-write-test-"


def check_folder(folder: str | Path, what: str = "output folder", hint: str = "choose another with --out DIR") -> Path:
    """``folder`` (``~`` expanded) if armtrack can create it (when missing) and write in it.

    Nothing is left behind: the probe is removed, and a missing folder is not created.

    Raises:
        ConfigError: a part of the path is a file, or a dangling link, or the folder (or its
            nearest existing parent) cannot be written; the message gives the OS's reason.
    """
    out = Path(folder).expanduser()
    existing = out
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    verb = f"write to the {what} {out}" if existing == out else f"create the {what} {out}"
    if existing.is_symlink() and not existing.exists():
        raise ConfigError(f"cannot {verb}: {existing} is a dangling symbolic link; {hint}")
    if not existing.is_dir():
        raise ConfigError(f"cannot {verb}: {existing} is a file, not a folder; {hint}")
    try:
        if existing == out:
            fd, probe = tempfile.mkstemp(prefix=_PROBE, dir=out)
            os.close(fd)
            os.unlink(probe)
        else:
            os.rmdir(tempfile.mkdtemp(prefix=_PROBE, dir=existing))
    except OSError as exc:
        where = "" if existing == out else f" in {existing}"
        raise ConfigError(f"cannot {verb}{where}: it does not accept new files ({exc.strerror}); {hint}") from None
    return out


def check_file(path: str | Path, *, overwrite: bool, what: str = "file", hint: str = "choose another path") -> Path:
    """``path`` (``~`` expanded) if a file may be written there: not a folder, not a symbolic
    link, not an existing file unless ``overwrite``, in a folder that can be written.

    Raises:
        ConfigError: a folder, or a folder that cannot be created or written.
        OverwriteError: the file exists (and ``overwrite`` is false) or is a symbolic link.
    """
    path = Path(path).expanduser()
    check_no_links([path])
    if path.is_dir():
        raise ConfigError(f"cannot write the {what} to {path}: it is a folder; give a file name")
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} already exists; pass --force (overwrite=True) to replace it")
    check_folder(path.parent, f"folder of the {what}", hint)
    return path


def replaceable(path: str | Path, *, overwrite: bool) -> Path:
    """``path`` if the library may write a file there (``SimulationResult.to_csv`` and the
    like): not a symbolic link, and not an existing file unless ``overwrite``.

    Raises:
        OverwriteError: the file exists and ``overwrite`` is false, or it is a symbolic link.
    """
    path = Path(path)
    if path.is_symlink():
        raise OverwriteError(
            f"{path} -> {os.readlink(path)} is a symbolic link; armtrack does not write through links "
            "(even with overwrite=True), which would create or replace a file elsewhere: remove the link "
            "or choose another path"
        )
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} exists; pass overwrite=True to replace it")
    return path


def check_no_links(paths: Iterable[str | Path]) -> None:
    """Raise :class:`OverwriteError` if any of ``paths`` is a symbolic link (dangling or not).

    Links of the folders above are followed as usual; only the files themselves are checked.
    """
    links = [Path(p) for p in paths if Path(p).is_symlink()]
    if links:
        shown = ", ".join(f"{p} -> {os.readlink(p)}" for p in links)
        raise OverwriteError(
            f"{shown}: {'is a symbolic link' if len(links) == 1 else 'are symbolic links'}; armtrack does not write "
            "through links (even with --force), which would create or replace a file elsewhere: remove the "
            f"link{'s' if len(links) > 1 else ''} or choose another folder with --out DIR"
        )
