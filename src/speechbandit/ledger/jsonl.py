"""The JSON Lines store: one event per line, each append flushed and fsynced.

A line is an event as compact JSON whose last field is the CRC-32 of the
bytes before it (``,"crc":N}``), written with a single ``write`` of the
event and its newline, then ``fsync``; a call returns only after that. A
crash can therefore leave at most the last line half-written (a prefix, no
newline): readers skip it with a
:class:`~speechbandit.ledger.errors.TornRecordWarning`, and the writer cuts it
off before its first append. Any other line that is not a whole, intact
event is a :class:`~speechbandit.ledger.errors.CorruptStoreError` naming its
line. Opening reads the first line and refuses a file that is not a ledger
before writing anything.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from ..closable import Closable
from ..errors import ClosedError, CorruptStoreError, ReadOnlyError, TornRecordWarning
from .events import Row, check_event, decode_line, encode_line, fast_row, row_of
from .files import StoreFile, open_file, os_error
from .snapshot import Snapshot, snapshot_from_rows

__all__ = ["JSONLStore"]

#: How every line this store writes begins: the first one is a config event.
_MAGIC = b'{"v":1,"type":"config",'


class JSONLStore(Closable):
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

    def __init__(self, path: Path, *, readonly: bool = False, create: bool = True) -> None:
        self._given = Path(path)
        self._file: StoreFile | None = open_file(self._given, readonly=readonly, create=create)
        self._path = self._file.path
        self._readonly = readonly
        self._created = self._file.created
        self._reader: IO[bytes] | None = None
        self._checkpoint: tuple[int, dict[str, Any]] | None = None
        self._torn_end: int | None = None
        self._appended = False
        try:
            self._is_new = self._recognise()
        except BaseException:
            self.close()
            raise

    @property
    def path(self) -> Path:
        """The file (symlinks resolved)."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether appending is refused."""
        return self._readonly

    @property
    def is_new(self) -> bool:
        """Whether the file holds no ledger yet."""
        return self._is_new and not self._appended

    def _fd(self) -> int:
        if self._file is None or self._file.fd < 0:
            raise ClosedError(f"{self._path} is closed or failed; reopen it", component="ledger")
        return self._file.fd

    def _recognise(self) -> bool:
        """Whether the file is empty (new); CorruptStoreError unless it starts as a ledger."""
        fd = self._fd()
        size = os.fstat(fd).st_size
        if size == 0:
            return True
        with open(self._path, "rb") as file:
            first = file.readline()
        if not first.endswith(b"\n"):
            if not first.startswith(_MAGIC[: len(first)]):
                raise CorruptStoreError(f"{self._path} is not a speechbandit ledger")
            self._find_torn_tail(size)  # the store's creation itself was cut short
            return True
        try:
            event = check_event(decode_line(first, f"{self._path}:1"), (str(self._path), 1))
        except CorruptStoreError as exc:
            from .legacy import legacy_error, sniff_jsonl

            if sniff_jsonl(first):
                raise legacy_error(self._path) from None
            raise CorruptStoreError(f"{self._path} is not a speechbandit ledger ({exc})") from None
        if event["type"] != "config":
            raise CorruptStoreError(f"{self._path}:1: the log does not start with a config event")
        if not self._readonly:
            self._find_torn_tail(size)
        return False

    def _find_torn_tail(self, size: int) -> None:
        """Note where a torn last line starts; the first append cuts it off."""
        fd = self._fd()
        if os.pread(fd, 1, size - 1) == b"\n":
            return
        end, chunk = size, 1 << 16
        while end > 0:
            start = max(end - chunk, 0)
            newline = os.pread(fd, end - start, start).rfind(b"\n")
            if newline >= 0:
                end = start + newline + 1
                break
            end = start
        tail = os.pread(fd, size - end, end)
        self._check_torn(tail, f"{self._path} at byte {end}")
        with open(self._path, "rb") as file:
            line = file.read(end).count(b"\n") + 1
        warnings.warn(
            f"{self._path}:{line}: the last line was never completely written "
            f"({size - end} bytes, no newline); it was not acknowledged and is cut off "
            "before the next write",
            TornRecordWarning,
            stacklevel=5,
        )
        self._torn_end = end

    @staticmethod
    def _check_torn(line: bytes, where: str) -> None:
        """A last line without newline is torn (skipped) unless only its newline was damaged."""
        if len(line) > 1 and line[-2:-1] == b"}":
            try:
                decode_line(line[:-1] + b"\n", where)
            except CorruptStoreError:
                return
            raise CorruptStoreError(f"{where}: the last record's newline is damaged")

    def _lines(self) -> Iterator[tuple[int, int, bytes]]:
        """(line number, offset, line) of every whole line; a torn last one is skipped."""
        offset = 0
        name = str(self._path)
        try:
            file = open(self._path, "rb")
        except OSError as exc:
            raise os_error(self._path, exc, "read the store") from None
        with file:
            for number, line in enumerate(file, start=1):
                if line[-1:] != b"\n":
                    self._check_torn(line, f"{name}:{number}")
                    if offset == self._torn_end:
                        return  # the writer said so on opening
                    warnings.warn(
                        f"{name}:{number}: skipping a last line that was never completely written "
                        f"({len(line)} bytes, no newline)",
                        TornRecordWarning,
                        stacklevel=4,
                    )
                    return
                yield number, offset, line
                offset += len(line)

    def _records(self, keep: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """(offset, event) per line; checkpoints are kept, or popped into ``_checkpoint``."""
        self._checkpoint = None
        name = str(self._path)
        for number, offset, line in self._lines():
            event = check_event(decode_line(line, f"{name}:{number}"), (name, number))
            checkpoint = event.get("checkpoint") if keep else event.pop("checkpoint", None)
            if checkpoint is not None:
                self._checkpoint = (offset, checkpoint)
            yield offset, event

    def scan(self) -> Iterator[Row]:
        """Every event in order, each checked; a torn last line is skipped with a warning.

        The common records go through :func:`~speechbandit.ledger.events.fast_row`.
        """
        self._checkpoint = None
        name = str(self._path)
        for number, offset, line in self._lines():
            row = fast_row(line, offset)
            if row is None:
                event = check_event(decode_line(line, f"{name}:{number}"), (name, number))
                checkpoint = event.pop("checkpoint", None)
                if checkpoint is not None:
                    self._checkpoint = (offset, checkpoint)
                row = row_of(offset, event, checkpoint is not None)
            yield row

    def snapshot(self) -> Snapshot:
        """The ledger's state, from one pass over the lines."""
        return snapshot_from_rows(self.scan(), self.where, lambda: self._checkpoint)

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its byte offset, in order (with its checkpoint, if asked)."""
        yield from self._records(keep=checkpoints)

    def where(self, seq: int) -> str:
        """``file line N`` for the line starting at byte ``seq`` (counted on demand)."""
        with open(self._path, "rb") as handle:
            line = handle.read(seq).count(b"\n") + 1
        return f"{self._path} line {line}"

    def event(self, seq: int) -> dict[str, Any]:
        """The event whose line starts at byte ``seq``."""
        if self._reader is None:
            self._reader = open(self._path, "rb")
        self._reader.seek(seq)
        line = self._reader.readline()
        where = f"{self._path} at byte {seq}"
        event = check_event(decode_line(line, where), where)
        event.pop("checkpoint", None)
        return event

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Write the events as lines with one write, then fsync; on failure, none stays."""
        if self._readonly:
            raise ReadOnlyError(f"{self._path} was opened read-only")
        fd = self._fd()
        lines = [encode_line(event) for event in events]
        try:
            if self._torn_end is not None:
                os.ftruncate(fd, self._torn_end)
                os.fsync(fd)
                self._torn_end = None
            start = os.lseek(fd, 0, os.SEEK_END)
        except OSError as exc:
            raise os_error(self._path, exc, "prepare the store for writing") from None
        offsets = []
        position = start
        for line in lines:
            offsets.append(position)
            position += len(line)
        data = memoryview(b"".join(lines))
        try:
            while data:
                written = os.write(fd, data)
                data = data[written:]
            os.fsync(fd)
        except OSError as exc:
            self._undo(fd, start)
            raise os_error(self._path, exc, "write the store") from None
        self._appended = True
        return offsets

    def _undo(self, fd: int, start: int) -> None:
        """Cut a failed append off; if even that fails, no more appends until a reopen."""
        try:
            os.ftruncate(fd, start)
            os.fsync(fd)
        except OSError:
            self.close()

    def discard(self) -> None:
        """Close; remove the file if this store created it and wrote nothing."""
        remove = self._created and not self._appended
        self.close()
        if remove:
            os.unlink(self._path)

    def close(self) -> None:
        """Close the file and release the lock (idempotent); the lock goes even if closing fails."""
        try:
            if self._reader is not None:
                reader, self._reader = self._reader, None
                reader.close()
        finally:
            if self._file is not None:
                file, self._file = self._file, None
                file.close()
