"""The JSON Lines store: one event per line, each append flushed and fsynced.

A line is written with a single ``write`` of the event and its newline, then
``fsync``; a call returns only after that. A crash can therefore leave at
most the last line half-written (no newline): readers skip it with a
:class:`~speechbandit.ledger.errors.TornRecordWarning`, and the next writer
cuts it off before appending. Any other line that is not a valid event is a
:class:`~speechbandit.ledger.errors.CorruptStoreError` naming its line.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from .errors import CorruptStoreError, LedgerClosedError, ReadOnlyError, TornRecordWarning
from .events import Row, check_event, row_of
from .snapshot import Snapshot, snapshot_from_rows
from .store import WriterLock

__all__ = ["JSONLStore"]

_CHUNK = 1 << 16
_DECODER = json.JSONDecoder()


def _dump(event: Mapping[str, Any]) -> bytes:
    return json.dumps(event, separators=(",", ":"), allow_nan=False).encode("ascii") + b"\n"


class JSONLStore:
    """An event log in a ``*.jsonl`` file (see the module docstring).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = JSONLStore(pathlib.Path(tempfile.mkdtemp()) / "log.jsonl")
    >>> store.append([{"v": 1, "type": "arm", "time": 0.0, "robot": "r1", "action": "add",
    ...                "arm": "SC", "arm_spec": {}, "checkpoint": {}}])
    [0]
    >>> [event["type"] for _, event in store.events()]
    ['arm']
    >>> store.close()
    """

    def __init__(self, path: Path, *, readonly: bool = False) -> None:
        self._path = Path(path)
        self._readonly = readonly
        self._fd: int | None = None
        self._reader: IO[bytes] | None = None
        self._checkpoint: tuple[int, dict[str, Any]] | None = None
        self._broken = False
        self._lock = None if readonly else WriterLock(self._path)
        if readonly:
            return
        try:
            created = not self._path.exists()
            self._fd = os.open(self._path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
            if created:
                directory = os.open(self._path.parent, os.O_RDONLY)
                try:
                    os.fsync(directory)
                finally:
                    os.close(directory)
            self._cut_torn_tail()
        except BaseException:
            self.close()
            raise

    @property
    def path(self) -> Path:
        """The file."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether appending is refused."""
        return self._readonly

    def _cut_torn_tail(self) -> None:
        assert self._fd is not None
        size = os.fstat(self._fd).st_size
        if size == 0 or os.pread(self._fd, 1, size - 1) == b"\n":
            return
        with open(self._path, "rb") as file:
            end = size
            while end > 0:
                start = max(end - _CHUNK, 0)
                file.seek(start)
                chunk = file.read(end - start)
                newline = chunk.rfind(b"\n")
                if newline >= 0:
                    end = start + newline + 1
                    break
                end = start
            file.seek(0)
            line = file.read(end).count(b"\n") + 1
        warnings.warn(
            f"{self._path}:{line}: the last line was never completely written "
            f"({size - end} bytes, no newline); it was not acknowledged and is cut off",
            TornRecordWarning,
            stacklevel=4,
        )
        os.truncate(self._path, end)
        os.fsync(self._fd)

    def _records(self, keep: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """(offset, event) per line; checkpoints are kept, or popped into ``_checkpoint``."""
        self._checkpoint = None
        offset = 0
        try:
            file = open(self._path, "rb")
        except FileNotFoundError:
            return
        name = str(self._path)
        decode = _DECODER.decode
        with file:
            for number, line in enumerate(file, start=1):
                if not line.endswith(b"\n"):
                    warnings.warn(
                        f"{name}:{number}: skipping a last line that was never completely written "
                        f"({len(line)} bytes, no newline)",
                        TornRecordWarning,
                        stacklevel=3,
                    )
                    return
                try:
                    event = decode(line.decode("utf-8"))
                except ValueError as exc:
                    raise CorruptStoreError(f"{name}:{number}: not a JSON event ({exc})") from None
                check_event(event, (name, number))
                checkpoint = event.get("checkpoint") if keep else event.pop("checkpoint", None)
                if checkpoint is not None:
                    self._checkpoint = (offset, checkpoint)
                yield offset, event
                offset += len(line)

    def scan(self) -> Iterator[Row]:
        """Every event in order; a torn last line is skipped with a warning."""
        for offset, event in self._records():
            yield row_of(offset, event)

    def snapshot(self) -> Snapshot:
        """The ledger's state, from one pass over the lines."""
        return snapshot_from_rows(self.scan(), self._path, lambda: self._checkpoint)

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its byte offset, in order (with its checkpoint, if asked)."""
        yield from self._records(keep=checkpoints)

    def event(self, seq: int) -> dict[str, Any]:
        """The event whose line starts at byte ``seq``."""
        if self._reader is None:
            self._reader = open(self._path, "rb")
        self._reader.seek(seq)
        line = self._reader.readline()
        where = f"{self._path} at byte {seq}"
        try:
            event = check_event(json.loads(line), where)
        except ValueError as exc:
            raise CorruptStoreError(f"{where}: not a JSON event ({exc})") from None
        event.pop("checkpoint", None)
        return event

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Write the events as lines with one write, then fsync."""
        if self._readonly:
            raise ReadOnlyError(f"{self._path} was opened read-only")
        if self._fd is None or self._broken:
            raise LedgerClosedError(f"{self._path} is closed or failed; reopen it")
        lines = [_dump(event) for event in events]
        start = os.fstat(self._fd).st_size
        offsets = []
        position = start
        for line in lines:
            offsets.append(position)
            position += len(line)
        data = memoryview(b"".join(lines))
        try:
            while data:
                written = os.write(self._fd, data)
                data = data[written:]
            os.fsync(self._fd)
        except BaseException:
            # A partial line may be on disk: no more appends until a reopen cuts it off.
            self._broken = True
            raise
        return offsets

    def close(self) -> None:
        """Close the file and release the lock (idempotent); the lock goes even if closing fails."""
        try:
            if self._reader is not None:
                reader, self._reader = self._reader, None
                reader.close()
            if self._fd is not None:
                fd, self._fd = self._fd, None
                os.close(fd)
        finally:
            if self._lock is not None:
                lock, self._lock = self._lock, None
                lock.release()
