"""The system calls of an output folder (:mod:`armtrack.io.folder`), each relative to the open
folder and never following a link: the flags, the lock, removing a temporary tree, taking disk
space, and the words of the errors.

The lock is ``flock`` on a lock file in the folder, taken without waiting. Its holder writes its
process id and command line into it, so that a refused command can name it; the holder removes
the file when it ends, while still holding it, and a command that locked a file just removed
sees its inode gone and takes the new one (the usual remedy of that race).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import logging
import os
import stat
import time
from pathlib import Path

from armtrack.errors import ArmtrackError, ConfigError, FolderInUseError, OverwriteError

DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW | os.O_CLOEXEC
NEW_FLAGS = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
_log = logging.getLogger("armtrack.io.folder")


def take_lock(dir_fd: int, path: Path, name: str) -> int | None:
    """The descriptor of the lock file ``name`` of the open folder ``dir_fd`` (``path``), locked;
    None on a file system without locks (said in a warning).

    Raises:
        FolderInUseError: another process holds it (naming it).
        OverwriteError / ConfigError: the lock file's place is a link or a folder.
    """
    from armtrack.io.provenance import command_line

    for _ in range(20):
        try:
            fd = os.open(name, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o644, dir_fd=dir_fd)
        except OSError as exc:
            raise open_error(path / name, exc) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "another armtrack command"
            os.close(fd)
            raise FolderInUseError(
                f"{path} is in use by {holder}; two armtrack commands never write to one folder: "
                "wait for that one to end, or choose another --out"
            ) from None
        except OSError as exc:  # a file system without locks: go on, and say so
            _log.warning("%s: no lock could be taken (%s); do not run a second command into it", path, exc)
            os.close(fd)
            return None
        try:
            same = os.stat(name, dir_fd=dir_fd, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the last holder removed this file as it ended: take the new one
            os.close(fd)
            continue
        text = f"pid {os.getpid()} ({command_line()}, since {time.strftime('%Y-%m-%d %H:%M:%S')})"
        os.ftruncate(fd, 0)
        os.pwrite(fd, text.encode(), 0)
        return fd
    raise FolderInUseError(f"{path}: its lock keeps changing hands; wait, or choose another --out")


def release_lock(dir_fd: int, name: str, fd: int) -> None:
    """Remove the lock file (while still holding it: a command waiting then retries) and release it."""
    with contextlib.suppress(OSError):
        os.unlink(name, dir_fd=dir_fd)
    os.close(fd)


def check_name(name: str) -> None:
    if not name or "/" in name or name in (".", "..") or "\0" in name:
        raise ConfigError(f"{name!r} is not a file name inside an output folder")


def open_error(path: Path, exc: OSError) -> ArmtrackError:
    if exc.errno == errno.ELOOP or os.path.islink(path):
        target = os.readlink(path) if os.path.islink(path) else "?"
        return OverwriteError(
            f"{path} -> {target}: is a symbolic link; armtrack does not write through links (even with --force), "
            "which would create or replace files elsewhere: remove the link or choose another folder with --out DIR"
        )
    if exc.errno in (errno.ENOTDIR, errno.EEXIST):
        return ConfigError(f"cannot write to {path}: it is a file, not a folder; choose another with --out DIR")
    return ConfigError(f"cannot write to {path} ({exc.strerror or exc}); choose another with --out DIR")


def remove_tree(dir_fd: int, name: str) -> None:
    """Remove the file, link or folder ``name`` of the open folder ``dir_fd`` (a folder with
    everything in it), never following a link."""
    with contextlib.suppress(OSError):
        if not stat.S_ISDIR(os.stat(name, dir_fd=dir_fd, follow_symlinks=False).st_mode):
            os.unlink(name, dir_fd=dir_fd)
            return
        fd = os.open(name, DIR_FLAGS, dir_fd=dir_fd)
        try:
            for entry in os.listdir(fd):
                remove_tree(fd, entry)
        finally:
            os.close(fd)
        os.rmdir(name, dir_fd=dir_fd)


def allocate(fd: int, size: int) -> None:
    """Allocate ``size`` bytes of ``fd`` on disk (zeros where the file system has no fallocate)."""
    try:
        os.posix_fallocate(fd, 0, size)
        return
    except OSError as exc:
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
            raise
    block = bytes(1 << 16)
    for start in range(0, size, len(block)):
        os.pwrite(fd, block[: min(len(block), size - start)], start)
    os.fsync(fd)
