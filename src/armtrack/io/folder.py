"""An output folder opened for writing: every file in it written atomically, never through a
symbolic link, and a lock that keeps a second armtrack command out.

:class:`OutputFolder` holds the folder open (``O_DIRECTORY | O_NOFOLLOW``) and does every
operation relative to that open folder (``openat``, ``renameat``, ``unlinkat``, ``mkdirat``), so
a link put at the folder's place or at a file's name after the checks of
:mod:`armtrack.io.outputs` is not followed either:

* a file is written to a temporary name of its own, ``.NAME.XXXXXXXX.armtrack-tmp``, created
  exclusively (``O_CREAT | O_EXCL | O_NOFOLLOW``) inside the folder, then flushed, ``fsync``-ed
  and renamed over ``NAME`` (and the folder ``fsync``-ed). A kill -9 at any moment leaves
  ``NAME`` as it was or whole, never truncated; the temporary file it leaves behind is removed
  by the next command that opens the folder;
* :meth:`OutputFolder.transaction` defers the renames of a group of files (one run's CSV,
  figures and summary) to its end: an interrupted run leaves none of them, and its rerun needs
  no ``--force``;
* :meth:`OutputFolder.reserve` takes a file's disk space before the work begins (the drive's
  log, so that a disk that fills during the drive cannot cost it);
* a write that fails (a full disk, a quota, an I/O error) raises
  :class:`~armtrack.errors.OutputError` naming the file; its temporary file is removed and the
  file of that name is left as it was;
* the lock: a lock file in the folder (``.armtrack.lock``, or ``.NAME.armtrack-lock`` for a
  single file), held with ``flock`` while the folder is open; a second command is refused
  (:class:`~armtrack.errors.FolderInUseError`) with the first one's process id and command
  line. The lock file is removed when the folder is closed, and so is a folder this object
  created when nothing was written in it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from armtrack.errors import ArmtrackError, ConfigError, OutputError
from armtrack.io.folder_ops import (
    DIR_FLAGS,
    NEW_FLAGS,
    allocate,
    check_name,
    open_error,
    release_lock,
    remove_tree,
    take_lock,
)

#: the lock file of a folder of outputs
LOCK = ".armtrack.lock"
#: the end of every temporary file's name
TMP_SUFFIX = ".armtrack-tmp"
_TMP = re.compile(r"^\.(?P<name>.+)\.[0-9a-f]{8}" + re.escape(TMP_SUFFIX) + "$")


def lock_name(file_name: str) -> str:
    """The lock of a single file written on its own (``bench --out FILE``, ``--plot-out FILE``)."""
    return f".{file_name[:200]}.armtrack-lock"


class OutputFolder:
    """A folder held open for writing (see the module docstring); a context manager that
    closes it (lock released and removed, folders it created and left empty removed)."""

    def __init__(
        self, path: Path, fd: int, *, created: tuple[Path, ...] = (), lock: str | None = LOCK, clean: bool | str = True
    ) -> None:
        """Take over the open folder ``fd``; ``lock`` its lock file (None: none, e.g. a subfolder
        under its parent's lock); ``clean`` removes the temporary files left behind (all of
        them, those of one file name, or none when unlocked)."""
        self.path = path
        self._fd = fd
        self._created = list(created)
        self._lock_fd: int | None = None
        self._lock_name = lock
        self._pending: list[tuple[str, str]] | None = None
        self._reserved: dict[str, tuple[int, str]] = {}
        self._children: list[tuple[OutputFolder, str | None]] = []
        self._scratch: list[str] = []
        self._closed = False
        try:
            if lock is not None:
                self._lock(lock)
            if clean:
                self._remove_stale(None if clean is True else str(clean))
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ opening and closing
    @classmethod
    def open(
        cls, path: str | Path, *, lock: str | None = LOCK, create: bool = True, clean: bool | str = True
    ) -> OutputFolder:
        """The folder ``path`` (the missing folders of its path created when ``create``), opened
        and locked (see :meth:`__init__`). The folder itself must not be a symbolic link.

        Raises:
            FolderInUseError: another command holds its lock.
            ConfigError / OverwriteError: it cannot be created or opened, or is a link.
        """
        path = Path(path)
        created: list[Path] = []
        missing = []
        p = path
        while create and not os.path.lexists(p) and p != p.parent:
            missing.append(p)
            p = p.parent
        try:
            for folder in reversed(missing):
                os.mkdir(folder)
                created.append(folder)
            fd = os.open(path, DIR_FLAGS)
        except OSError as exc:
            for folder in reversed(created):
                with contextlib.suppress(OSError):
                    os.rmdir(folder)
            raise open_error(path, exc) from None
        return cls(path, fd, created=tuple(created), lock=lock, clean=clean)

    def __enter__(self) -> OutputFolder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release everything: reserved space, the lock (its file removed), the folder."""
        if self._closed:
            return
        self._closed = True
        for child, name in reversed(self._children):
            child.close()
            if name is not None:  # a subfolder this object created: removed if left empty
                with contextlib.suppress(OSError):
                    os.rmdir(name, dir_fd=self._fd)
        for fd, tmp in self._reserved.values():
            with contextlib.suppress(OSError):
                os.close(fd)
            self._discard(tmp)
        self._reserved.clear()
        for name in self._scratch:
            remove_tree(self._fd, name)
        if self._lock_fd is not None and self._lock_name is not None:
            release_lock(self._fd, self._lock_name, self._lock_fd)
            self._lock_fd = None
        os.close(self._fd)
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                os.rmdir(folder)

    def _lock(self, name: str) -> None:
        self._lock_fd = take_lock(self._fd, self.path, name)
        if self._lock_fd is None:
            self._lock_name = None

    def _remove_stale(self, only: str | None) -> None:
        """Remove the temporary files (and scratch folders) an interrupted command left (those
        of ``only``, or all)."""
        with os.scandir(self._fd) as entries:
            stale = [e.name for e in entries if (m := _TMP.match(e.name)) and only in (None, m["name"])]
        for name in stale:
            remove_tree(self._fd, name)

    def scratch(self) -> Path:
        """A private folder inside this one (``.scratch.XXXXXXXX.armtrack-tmp``, mode 0700) for
        files a command needs while it runs but does not keep; removed, with its files, when the
        folder is closed (or by the next command, after a kill)."""
        for _ in range(100):
            name = f".scratch.{secrets.token_hex(4)}{TMP_SUFFIX}"
            try:
                os.mkdir(name, 0o700, dir_fd=self._fd)
            except FileExistsError:
                continue
            except OSError as exc:
                raise self._write_error(name, exc) from None
            self._scratch.append(name)
            return self.path / name
        raise OutputError(f"cannot create a scratch folder in {self.path}")  # pragma: no cover

    def subfolder(self, name: str) -> OutputFolder:
        """The folder ``name`` inside this one (created if missing), under this folder's lock.

        Raises:
            OverwriteError: ``name`` is a symbolic link.
            ConfigError: ``name`` is a file.
        """
        check_name(name)
        try:
            os.mkdir(name, dir_fd=self._fd)
            made: str | None = name
        except FileExistsError:
            made = None
        except OSError as exc:
            raise self._write_error(name, exc) from None
        try:
            fd = os.open(name, DIR_FLAGS, dir_fd=self._fd)
        except OSError as exc:
            raise open_error(self.path / name, exc) from None
        child = OutputFolder(self.path / name, fd, lock=None, clean=self._lock_name is not None)
        self._children.append((child, made))
        return child

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def file(self, name: str, mode: str = "wb") -> Iterator[IO[Any]]:
        """A file object to write ``name`` with (``"wb"``, or ``"w"``: UTF-8 text, no newline
        translation); the file takes its name when the block ends without an error (at the end
        of the :meth:`transaction`, inside one), else it is removed."""
        fd, tmp = self._temporary(name)
        try:
            text = "b" not in mode
            with os.fdopen(fd, mode, encoding="utf-8" if text else None, newline="" if text else None) as fh:
                yield fh
                fh.flush()
                os.fsync(fh.fileno())
        except BaseException as exc:
            self._discard(tmp)
            if isinstance(exc, OSError) and not isinstance(exc, ArmtrackError):
                raise self._write_error(name, exc) from None
            raise
        self._place(tmp, name)

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Write ``data`` as ``name`` (through its reserved space, if :meth:`reserve` took one)."""
        if name not in self._reserved:
            with self.file(name) as fh:
                fh.write(data)
            return self.path / name
        fd, tmp = self._reserved.pop(name)
        try:
            try:
                view = memoryview(data)
                while view:
                    view = view[os.pwrite(fd, view, len(data) - len(view)) :]
                os.ftruncate(fd, len(data))
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError as exc:
            self._discard(tmp)
            raise self._write_error(name, exc) from None
        self._place(tmp, name)
        return self.path / name

    def write_text(self, name: str, text: str) -> Path:
        return self.write_bytes(name, text.encode("utf-8"))

    def reserve(self, name: str, size: int) -> None:
        """Take ``size`` bytes on disk now for the file ``name`` written later by :meth:`write_bytes`.

        Raises:
            OutputError: the space cannot be taken (a full disk, a file size limit); nothing is left.
        """
        fd, tmp = self._temporary(name)
        try:
            allocate(fd, size)
        except OSError as exc:
            os.close(fd)
            self._discard(tmp)
            raise self._write_error(name, exc, f"cannot keep {size / 2**20:.1f} MiB for") from None
        self._reserved[name] = (fd, tmp)

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        """Files written inside take their names together at the end; none if it raises."""
        if self._pending is not None:  # inside another: that one places them
            yield
            return
        self._pending = []
        try:
            yield
        except BaseException:
            for tmp, _ in self._pending:
                self._discard(tmp)
            raise
        finally:
            pending, self._pending = self._pending, None
        for i, (tmp, name) in enumerate(pending):
            try:
                os.rename(tmp, name, src_dir_fd=self._fd, dst_dir_fd=self._fd)
            except OSError as exc:
                for later, _ in pending[i:]:
                    self._discard(later)
                raise self._write_error(name, exc) from None
        self._sync()

    def remove(self, name: str) -> None:
        """Remove the file ``name`` (a link is removed itself, never what it points to)."""
        check_name(name)
        try:
            os.unlink(name, dir_fd=self._fd)
        except FileNotFoundError:
            pass
        except OSError as exc:
            raise self._write_error(name, exc, "cannot remove") from None

    # ------------------------------------------------------------------ reading
    def stat(self, name: str) -> os.stat_result | None:
        """The ``lstat`` of ``name`` (a link's own), or None when nothing is there."""
        try:
            return os.stat(name, dir_fd=self._fd, follow_symlinks=False)
        except FileNotFoundError:
            return None

    def kind(self, name: str) -> str | None:
        """``"file"``, ``"folder"``, ``"link"``, ``"other"``, or None when nothing is there."""
        info = self.stat(name)
        if info is None:
            return None
        mode = info.st_mode
        if stat.S_ISLNK(mode):
            return "link"
        return "file" if stat.S_ISREG(mode) else "folder" if stat.S_ISDIR(mode) else "other"

    def names(self) -> list[str]:
        """The names in the folder (sorted), temporary files and the lock left out."""
        return sorted(n for n in os.listdir(self._fd) if not _TMP.match(n) and n != self._lock_name)

    def read_bytes(self, name: str, limit: int) -> bytes:
        """The bytes of the regular file ``name`` (never through a link), at most ``limit``.

        Raises:
            ConfigError: a link, not a regular file, or larger than ``limit``.
        """
        kind = self.kind(name)
        if kind != "file":
            what = {"link": "a symbolic link", "folder": "a folder", None: "missing"}.get(kind, "not a regular file")
            raise ConfigError(f"{self.path / name} is {what}; armtrack wrote a file there")
        fd = os.open(name, os.O_RDONLY | os.O_NOFOLLOW | os.O_CLOEXEC, dir_fd=self._fd)
        with os.fdopen(fd, "rb") as fh:
            data = fh.read(limit + 1)
        if len(data) > limit:
            raise ConfigError(f"{self.path / name} is larger than {limit / 2**20:g} MiB; it is not armtrack's")
        return data

    # ------------------------------------------------------------------ helpers
    def _temporary(self, name: str) -> tuple[int, str]:
        check_name(name)
        for _ in range(100):
            tmp = f".{name[:200]}.{secrets.token_hex(4)}{TMP_SUFFIX}"
            try:
                return os.open(tmp, NEW_FLAGS, 0o666, dir_fd=self._fd), tmp
            except FileExistsError:
                continue
            except OSError as exc:
                raise self._write_error(name, exc) from None
        raise OutputError(f"cannot create a temporary file for {self.path / name}")  # pragma: no cover

    def _place(self, tmp: str, name: str) -> None:
        if self._pending is not None:
            self._pending.append((tmp, name))
            return
        try:
            os.rename(tmp, name, src_dir_fd=self._fd, dst_dir_fd=self._fd)
        except OSError as exc:
            self._discard(tmp)
            raise self._write_error(name, exc) from None
        self._sync()

    def _sync(self) -> None:
        with contextlib.suppress(OSError):  # some file systems cannot sync a folder
            os.fsync(self._fd)

    def _discard(self, tmp: str) -> None:
        with contextlib.suppress(OSError):
            os.unlink(tmp, dir_fd=self._fd)

    def _write_error(self, name: str, exc: OSError, verb: str = "cannot write") -> OutputError:
        code = errno.errorcode.get(exc.errno or 0, "")
        why = f"{exc.strerror or exc}" + (f", {code}" if code else "")
        fix = "free space there" if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG) else "check the disk"
        error = OutputError(
            f"{verb} {self.path / name} ({why}); nothing was left half-written and the file of that name, "
            f"if any, is as it was: {fix}, or choose another --out"
        )
        error.reason = exc.strerror or str(exc)  # the system's words, for callers that phrase their own
        return error


__all__ = ["LOCK", "TMP_SUFFIX", "OutputFolder", "lock_name"]
