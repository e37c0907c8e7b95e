"""The storage protocol behind the ledger, the single-writer lock, and backend choice."""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from ..errors import InvalidArgumentError
from .errors import StoreLockedError
from .snapshot import Snapshot

__all__ = ["SUFFIXES", "EventStore", "WriterLock", "open_store"]

#: File name endings and the backend each selects.
SUFFIXES = {".db": "sqlite", ".sqlite": "sqlite", ".sqlite3": "sqlite", ".jsonl": "jsonl"}


@runtime_checkable
class EventStore(Protocol):
    """An append-only, durable log of ledger events.

    A writing store holds :class:`WriterLock` for its whole life; any number
    of read-only stores may be open beside it.
    """

    @property
    def path(self) -> Path:
        """Where the store lives."""
        ...

    @property
    def readonly(self) -> bool:
        """Whether :meth:`append` is refused."""
        ...

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Write ``events`` atomically and durably; their sequence numbers, in order.

        When this returns, the events survive a crash of the process (and, as
        far as the disk keeps its promises, of the machine).
        """
        ...

    def snapshot(self) -> Snapshot:
        """The ledger's state as the log says (see :class:`Snapshot`), read consistently."""
        ...

    def event(self, seq: int) -> dict[str, Any]:
        """The whole event at ``seq`` (without its checkpoint)."""
        ...

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its sequence number, in log order.

        Checkpoints are left out unless ``checkpoints`` is true.
        """
        ...

    def close(self) -> None:
        """Release the file(s) and the lock."""
        ...


class WriterLock:
    """An exclusive :func:`fcntl.flock` on ``<store>.lock``: one writer per store.

    The kernel drops the lock when its holder exits, however it exits, so a
    killed robot never leaves a stale lock behind.
    """

    def __init__(self, store: Path) -> None:
        self.path = store.with_name(store.name + ".lock")
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise StoreLockedError(
                f"{store} is open for writing by another learner (process {holder}); "
                "open it with readonly=True to read it meanwhile"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
        self._fd: int | None = fd

    def release(self) -> None:
        """Give the lock up (idempotent)."""
        if self._fd is not None:
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None


def backend_of(path: Path) -> str:
    """``"sqlite"`` or ``"jsonl"``, from the file name's ending."""
    kind = SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise InvalidArgumentError(
            f"cannot tell the store type of {str(path)!r}: name it *.db (SQLite) or *.jsonl"
        )
    return kind


def open_store(path: str | os.PathLike[str], *, readonly: bool = False) -> EventStore:
    """Open (or, for writing, create) the store at ``path``; the backend follows the suffix.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = open_store(pathlib.Path(tempfile.mkdtemp()) / "events.jsonl")
    >>> store.snapshot().decisions
    {}
    >>> store.close()
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidArgumentError(f"a store path must be a str or a path, got {path!r}")
    location = Path(path)
    kind = backend_of(location)
    if readonly and not location.exists():
        raise InvalidArgumentError(f"there is no store at {str(location)!r} to read")
    if kind == "sqlite":
        from .sqlite import SQLiteStore

        return SQLiteStore(location, readonly=readonly)
    from .jsonl import JSONLStore

    return JSONLStore(location, readonly=readonly)
