"""Opening a store's file: the path checked, the file recognised-ready, the writer lock taken.

Both backends open their file through :func:`open_file`, so both refuse the
same paths with the same messages, and both lock the file itself (see
:mod:`.lock`) before they read or write a byte of it.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

import attrs

from ..closable import Closable
from ..errors import InvalidArgumentError
from .errors import LedgerError, StoreWriteError
from .lock import WriterLock, close_later, file_key

__all__ = ["StoreFile", "open_file", "os_error"]


@attrs.define
class StoreFile(Closable):
    """A store's file, open: its resolved path, descriptor, lock, and whether we created it."""

    path: Path
    fd: int
    lock: WriterLock | None
    created: bool
    key: tuple[int, int]

    def close(self) -> None:
        """Close the descriptor, then release the lock (idempotent).

        The descriptor closes only once no SQLite connection of this process
        has the file open (see :mod:`.lock`).
        """
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            try:
                close_later(self.key, fd)
            finally:
                if self.lock is not None:
                    lock, self.lock = self.lock, None
                    lock.release()


def os_error(path: Path, exc: OSError, doing: str) -> LedgerError:
    """The ledger error for an OS error on ``path``: disk full and size limits say so."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        reason = (
            "the disk is full" if exc.errno != errno.EFBIG else "the file size limit is reached"
        )
        return StoreWriteError(
            f"{path}: cannot {doing}: {reason} ({exc.strerror}); nothing was kept"
        )
    return LedgerError(f"{path}: cannot {doing}: {exc.strerror or exc}")


def open_file(path: Path, *, readonly: bool, create: bool) -> StoreFile:
    """Open ``path`` (symlinks resolved), lock it for a writer, create it empty if asked."""
    try:
        real = Path(os.path.realpath(path))
    except (OSError, RecursionError, ValueError) as exc:
        raise InvalidArgumentError(f"{str(path)!r} is not a usable store path: {exc}") from None
    if real.is_dir():
        raise InvalidArgumentError(f"{str(path)!r} is a folder, not a store file")
    if not real.parent.is_dir():
        raise InvalidArgumentError(f"{str(path)!r}: the folder {str(real.parent)!r} does not exist")
    created = False
    try:
        try:
            fd = os.open(real, os.O_RDONLY if readonly else os.O_RDWR)
        except FileNotFoundError:
            if not create:
                raise InvalidArgumentError(f"there is no store at {str(path)!r}") from None
            try:
                fd = os.open(real, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
                created = True
            except FileExistsError:  # another writer created it meanwhile
                fd = os.open(real, os.O_RDWR)
    except IsADirectoryError:
        raise InvalidArgumentError(f"{str(path)!r} is a folder, not a store file") from None
    except OSError as exc:
        raise os_error(real, exc, "open the store") from None
    try:
        lock = None if readonly else WriterLock(real, fd)
    except BaseException:
        os.close(fd)  # a file we created stays: whoever holds the lock now owns it
        raise
    return StoreFile(real, fd, lock, created, file_key(fd))
