"""The one policy of the places armtrack writes to, for every command (``run``, ``track``,
``paper``, ``certify``, ``sweep``, ``compare``, ``drive``, ``bench``, ``excite``, ``identify``)
and the library's writers.

A command calls :func:`output_folder` (a folder of files) or :func:`output_file` (a single
file) before any work, and writes every file through the
:class:`~armtrack.io.folder.OutputFolder` it gets (a new command gets the whole policy from that
one call):

* **checked before work** (:func:`check_output_folder`, nothing created): every existing part of
  the path is a folder, the folder can really be written (a probe file is created and removed:
  permission bits do not tell about read-only mounts, and ``root`` passes every permission
  check), it is not under ``/proc`` or ``/sys``, no name in its path is longer than the file
  system allows, no file the command writes is a folder or (without ``overwrite``) exists;
* **never through a symbolic link**: not the folder itself, nor any file, subfolder, lock or
  temporary name in it, dangling or not, even with ``--force``/``overwrite=True`` (that would
  create, replace or delete a file elsewhere). Links in the path *above* the folder are the
  user's own and are followed;
* **atomic writes** with temporary files created exclusively inside the folder, and **a lock**
  so that two commands never share a folder: see :mod:`armtrack.io.folder`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from armtrack.errors import ConfigError, OverwriteError
from armtrack.io.folder import LOCK, OutputFolder, lock_name

_PROBE = ".armtrack-write-test-"
#: file systems of the kernel: they hold no files of the user's
KERNEL_FOLDERS = ("/proc", "/sys")
#: the longest name of a file or folder most file systems take (bytes), when it cannot be asked
NAME_MAX = 255
#: the longest path armtrack writes to (bytes), leaving room for its own file names
PATH_MAX = 4000
_HINT = "choose another with --out DIR"


def check_folder(folder: str | Path, what: str = "output folder", hint: str = _HINT) -> Path:
    """``folder`` (``~`` expanded) if armtrack can create it (when missing) and write in it.

    Nothing is left behind: the probe is removed, and a missing folder is not created.

    Raises:
        ConfigError: a part of the path is a file, or a dangling link; the folder is under
            ``/proc`` or ``/sys``; a name in its path is too long; the folder (or its nearest
            existing parent) cannot be written. The message gives the reason.
        OverwriteError: the folder itself is a symbolic link.
    """
    out = check_path(folder, what, hint)
    existing = out
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    verb = f"write to the {what} {out}" if existing == out else f"create the {what} {out}"
    if existing.is_symlink() and not existing.exists():
        raise ConfigError(f"cannot {verb}: {existing} is a dangling symbolic link; {hint}")
    _check_kernel(out, existing, verb, hint)
    if existing == out and out.is_symlink():
        raise OverwriteError(
            f"cannot {verb}: it is a symbolic link (-> {os.readlink(out)}); armtrack does not write through links "
            f"(even with --force), which would put the files elsewhere: give the folder itself "
            f"({out.resolve()}) or remove the link"
        )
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


def check_path(path: str | Path, what: str = "output folder", hint: str = _HINT) -> Path:
    """``path`` with ``~`` expanded, if it can name a file at all: no NUL byte, no name in it
    longer than the file system allows (:data:`NAME_MAX`), not longer than :data:`PATH_MAX`.

    Raises:
        ConfigError: naming the part that is too long and the limit.
    """
    text = os.fspath(path)
    if "\0" in text:
        raise ConfigError(f"the {what} {text!r} contains a NUL character, which no file name may; {hint}")
    out = Path(text).expanduser()
    encoded = os.fsencode(out)
    if len(encoded) > PATH_MAX:
        raise ConfigError(
            f"the {what} is a path of {len(encoded)} bytes; armtrack writes to paths of at most {PATH_MAX}; {hint}"
        )
    longest = max(out.parts, key=lambda part: len(os.fsencode(part)), default="")
    size, limit = len(os.fsencode(longest)), _name_max(out)
    if size > limit:
        raise ConfigError(
            f"the {what} {str(out)[:60]}…: the name {longest[:24]!r}… is {size} bytes long; the file system takes "
            f"names of at most {limit} bytes; {hint}"
        )
    return out


def _name_max(path: Path) -> int:
    existing = path
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    try:
        return min(int(os.pathconf(existing, "PC_NAME_MAX")), 4096)
    except (OSError, ValueError):
        return NAME_MAX


def _check_kernel(out: Path, existing: Path, verb: str, hint: str) -> None:
    for where in (Path(os.path.abspath(out)), existing.resolve()):
        top = "/" + where.parts[1] if len(where.parts) > 1 else "/"
        if top in KERNEL_FOLDERS:
            raise ConfigError(
                f"cannot {verb}: {where} is in {top}, a file system of the kernel that holds no files of yours; {hint}"
            )


def check_file(path: str | Path, *, overwrite: bool, what: str = "file", hint: str = "choose another path") -> Path:
    """``path`` (``~`` expanded) if a file may be written there: not a folder, not a symbolic
    link, not an existing file unless ``overwrite``, in a folder that can be written.

    Raises:
        ConfigError: a folder, or a folder that cannot be created or written.
        OverwriteError: the file exists (and ``overwrite`` is false) or is a symbolic link.
    """
    path = check_path(path, what, hint)
    check_no_links([path])
    if path.is_dir():
        raise ConfigError(f"cannot write the {what} to {path}: it is a folder; give a file name")
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} already exists; pass --force (overwrite=True) to replace it")
    check_folder(path.parent, f"folder of the {what}", hint)
    check_no_links([path.parent / lock_name(path.name)])
    return path


def check_output_folder(
    folder: str | Path,
    *,
    files: Iterable[str] = (),
    folders: Iterable[str] = (),
    overwrite: bool = False,
    what: str = "output folder",
    hint: str = _HINT,
) -> Path:
    """Every check of the policy on ``folder`` and the ``files`` and subfolders (``folders``)
    a command writes in it, before any work; nothing is created.

    Raises:
        ConfigError: see :func:`check_folder`; a file's place is a folder, or a subfolder's a file.
        OverwriteError: a link among them (or the folder itself); a file that exists, unless
            ``overwrite`` (listing them all).
    """
    out = check_folder(folder, what, hint)
    files, folders = list(files), list(folders)
    check_no_links([out / name for name in (*files, *folders, LOCK)])
    for name in folders:
        if (out / name).exists() and not (out / name).is_dir():
            raise ConfigError(f"{out / name} is a file, but armtrack keeps a folder there; move it away or {hint}")
    for name in files:
        if (out / name).is_dir():
            raise ConfigError(f"cannot write {out / name}: it is a folder; move it away or {hint}")
    existing = [out / name for name in files if (out / name).exists()]
    if existing and not overwrite:
        raise OverwriteError(
            f"{', '.join(map(str, existing))} already exist{'s' if len(existing) == 1 else ''}; "
            f"pass --force (overwrite=True) to replace, or {hint}"
        )
    return out


def output_folder(
    folder: str | Path,
    *,
    files: Sequence[str] = (),
    folders: Sequence[str] = (),
    overwrite: bool = False,
    what: str = "output folder",
    hint: str = _HINT,
) -> OutputFolder:
    """:func:`check_output_folder`, then the folder created (if missing), opened and locked
    for the command's life: use it as ``with output_folder(out, files=[...]) as folder:``.

    Raises:
        FolderInUseError: another armtrack command writes to it now (and the errors of
            :func:`check_output_folder`).
    """
    out = check_output_folder(folder, files=files, folders=folders, overwrite=overwrite, what=what, hint=hint)
    return OutputFolder.open(out)


def output_file(
    path: str | Path, *, overwrite: bool, what: str = "file", hint: str = "choose another path"
) -> OutputFolder:
    """:func:`check_file`, then its folder opened with a lock of that file only: write it with
    ``with output_file(path, overwrite=force) as folder: folder.write_text(path.name, text)``."""
    path = check_file(path, overwrite=overwrite, what=what, hint=hint)
    return OutputFolder.open(path.parent, lock=lock_name(path.name), clean=path.name)


@contextlib.contextmanager
def atomic_file(path: str | Path, *, overwrite: bool, mode: str = "wb") -> Iterator[IO[Any]]:
    """A file object to write ``path`` with, atomically (the library's writers:
    ``SimulationResult.to_csv`` and the like): ``path`` is checked by :func:`replaceable`, its
    folder must exist (links in its path are followed: it is the caller's own path); the file
    takes its name when the block ends (see :meth:`OutputFolder.file`)."""
    path = replaceable(path, overwrite=overwrite)
    parent = Path(os.path.realpath(path.parent))  # the caller's own path: its links are followed
    with OutputFolder.open(parent, lock=None, create=False, clean=False) as folder, folder.file(path.name, mode) as fh:
        yield fh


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


__all__ = [
    "KERNEL_FOLDERS",
    "OutputFolder",
    "atomic_file",
    "check_file",
    "check_folder",
    "check_no_links",
    "check_output_folder",
    "check_path",
    "output_file",
    "output_folder",
    "replaceable",
]
