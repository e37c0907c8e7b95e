"""The storage protocol behind the ledger, the store suffixes, and the backend registry.

A backend is chosen by the file name's ending (:data:`STORE_SUFFIXES`) and
imported only when a store of its kind is opened; the backends import this
module's neighbours (:mod:`.lock`, :mod:`.events`), never this module, so
there is no import cycle.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final, Protocol, runtime_checkable

from ..errors import InvalidArgumentError
from .snapshot import Snapshot

__all__ = ["BACKENDS", "STORE_SUFFIXES", "EventStore", "backend_of", "open_store"]

#: Every file name ending a store may have; the backend follows it.
STORE_SUFFIXES: Final = (".db", ".sqlite", ".sqlite3", ".jsonl")

#: Backend of each suffix: (module, class), imported on first use.
BACKENDS: Final = {
    ".db": ("speechbandit.ledger.sqlite", "SQLiteStore"),
    ".sqlite": ("speechbandit.ledger.sqlite", "SQLiteStore"),
    ".sqlite3": ("speechbandit.ledger.sqlite", "SQLiteStore"),
    ".jsonl": ("speechbandit.ledger.jsonl", "JSONLStore"),
}


@runtime_checkable
class EventStore(Protocol):
    """An append-only, durable log of ledger events.

    A writing store holds a :class:`~speechbandit.ledger.lock.WriterLock` on
    its file for its whole life; any number of read-only stores may be open
    beside it. Opening recognises the file (a ledger, or empty) before
    writing a byte; a new store is written by its first :meth:`append`.
    """

    @property
    def path(self) -> Path:
        """Where the store lives."""
        ...

    @property
    def readonly(self) -> bool:
        """Whether :meth:`append` is refused."""
        ...

    @property
    def is_new(self) -> bool:
        """Whether the file holds no ledger yet (absent or empty when opened, nothing appended)."""
        ...

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Write ``events`` atomically and durably; their sequence numbers, in order.

        When this returns, the events survive a crash of the process (and, as
        far as the disk keeps its promises, of the machine). When it raises,
        none of them is in the store.
        """
        ...

    def snapshot(self) -> Snapshot:
        """The ledger's state as the log says (see :class:`Snapshot`), read consistently."""
        ...

    def event(self, seq: int) -> dict[str, Any]:
        """The whole event at ``seq`` (without its checkpoint)."""
        ...

    def where(self, seq: int) -> str:
        """Where the event at ``seq`` is, for error messages (``file line N``)."""
        ...

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its sequence number, in log order.

        Checkpoints are left out unless ``checkpoints`` is true.
        """
        ...

    def verify(self) -> tuple[int, bytes]:
        """Check every record (checksum, sequence number, chain link, fields).

        Returns the number of records and the chain head; raises
        CorruptStoreError naming the first record that fails.
        """
        ...

    def discard(self) -> None:
        """Close, and remove the file if this store created it and never appended."""
        ...

    def close(self) -> None:
        """Release the file(s) and the lock."""
        ...


def backend_of(path: Path) -> tuple[str, str]:
    """The (module, class) of the backend for ``path``'s ending."""
    backend = BACKENDS.get(path.suffix.lower())
    if backend is None:
        endings = ", ".join(STORE_SUFFIXES)
        raise InvalidArgumentError(
            f"cannot tell the store type of {str(path)!r}: name it *.db (SQLite) or *.jsonl "
            f"(a store ends in one of {endings})"
        )
    return backend


def open_store(
    path: str | os.PathLike[str], *, readonly: bool = False, create: bool = True
) -> EventStore:
    """Open the store at ``path``; the backend follows the suffix.

    A writer (``readonly=False``) takes the store's one-writer lock. With
    ``create`` a missing file is created empty (and locked); it holds a ledger
    after the first append. Nothing is written on opening.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = open_store(pathlib.Path(tempfile.mkdtemp()) / "events.jsonl")
    >>> store.is_new, store.snapshot().decisions
    (True, {})
    >>> store.close()
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidArgumentError(f"a store path must be a str or a path, got {path!r}")
    location = Path(path)
    module, name = backend_of(location)
    backend = getattr(importlib.import_module(module), name)
    store: EventStore = backend(location, readonly=readonly, create=create and not readonly)
    return store
