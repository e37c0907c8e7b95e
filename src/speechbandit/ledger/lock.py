"""The one-writer lock: an OS lock on the store file itself, whatever name it is opened by.

A writer takes an exclusive :func:`fcntl.flock` on the store's file, so every
name of that file (a symlink, a hard link, a relative path) meets the same
lock: the kernel locks the inode, not the name. It drops the lock when its
holder exits, however it exits, so a killed robot leaves no stale lock. A
refused writer is told the holder's process id and command line, read from
``/proc/locks`` (Linux); elsewhere the message says the system does not name
it.

SQLite keeps POSIX record locks on the same file, and POSIX drops all of a
process's record locks on a file when *any* descriptor of that file is
closed. So a lock's descriptor is closed only once no SQLite connection of
this process has the file open (:func:`hold_file` counts them), the way
SQLite itself defers closing its own descriptors.
"""

from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path

import attrs

from .errors import StoreLockedError

__all__ = ["WriterLock", "close_later", "file_key", "hold_file", "holder_of", "release_file"]


@attrs.define
class _OpenFile:
    """This process's SQLite connections on one file, and the descriptors waiting for none."""

    connections: int = 0
    waiting: list[int] = attrs.Factory(list)


_guard = threading.Lock()
_files: dict[tuple[int, int], _OpenFile] = {}


def file_key(fd: int) -> tuple[int, int]:
    """The (device, inode) of the open file ``fd``: what the lock is about."""
    status = os.fstat(fd)
    return status.st_dev, status.st_ino


def hold_file(key: tuple[int, int]) -> None:
    """Count one more SQLite connection of this process on the file ``key``."""
    with _guard:
        _files.setdefault(key, _OpenFile()).connections += 1


def release_file(key: tuple[int, int]) -> None:
    """One connection fewer; close the descriptors that waited for none to be left."""
    with _guard:
        entry = _files.get(key)
        if entry is None:
            return
        entry.connections -= 1
        if entry.connections <= 0:
            del _files[key]
            for fd in entry.waiting:
                os.close(fd)


def close_later(key: tuple[int, int], fd: int) -> None:
    """Close ``fd`` now, or once no SQLite connection of this process has its file open."""
    with _guard:
        entry = _files.get(key)
        if entry is None:
            os.close(fd)
        else:
            entry.waiting.append(fd)


def holder_of(key: tuple[int, int]) -> str:
    """Who holds the flock on the file ``key``: ``process 123 (python robot.py)``."""
    device, inode = key
    wanted = f"{os.major(device):02x}:{os.minor(device):02x}:{inode}"
    try:
        with open("/proc/locks", encoding="ascii", errors="replace") as locks:
            for line in locks:
                fields = line.split()
                # "1: FLOCK  ADVISORY  WRITE 1234 fe:00:5456939 0 EOF"
                if len(fields) >= 6 and fields[1] == "FLOCK" and fields[5] == wanted:
                    pid = fields[4]
                    return f"process {pid}{_command(pid)}"
    except OSError:
        pass
    return "another process (this system does not say which)"


def _command(pid: str) -> str:
    if int(pid) == os.getpid():
        return ", this process"
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as file:
            words = file.read(300).split(b"\0")
    except OSError:
        return ""
    text = " ".join(word.decode("utf-8", "replace") for word in words if word)
    return f" ({text[:120]})" if text else ""


class WriterLock:
    """An exclusive :func:`fcntl.flock` on the store file opened as ``fd``: one writer per file.

    Raises :class:`StoreLockedError` naming the holder when another open
    description of the same file (another learner, in this process or
    another, by any name) holds it. ``fd`` stays the caller's.
    """

    def __init__(self, path: Path, fd: int) -> None:
        self.key = file_key(fd)
        # A description of our own, so that closing the caller's descriptor
        # neither drops the lock nor is dropped by it.
        reopen = f"/proc/self/fd/{fd}" if os.path.isdir("/proc/self/fd") else path
        own = os.open(reopen, os.O_RDONLY)
        try:
            if file_key(own) != self.key:
                raise StoreLockedError(f"{path} was replaced while it was being opened; retry")
            fcntl.flock(own, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(own)
            raise StoreLockedError(
                f"{path} is open for writing by another learner ({holder_of(self.key)}); "
                "open it with readonly=True to read it meanwhile"
            ) from None
        except BaseException:
            os.close(own)
            raise
        self._fd: int | None = own

    def release(self) -> None:
        """Give the lock up (idempotent)."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            try:
                fcntl.flock(fd, fcntl.LOCK_UN)
            finally:
                close_later(self.key, fd)
