"""The JSON Lines store: one event per line, each append flushed and fsynced.

A line is ``{"seq":N,`` (its sequence number, 1, 2, 3...), the event as
compact JSON, its hash-chain link (``"chain"``: BLAKE2b of the previous
link and the bytes before it) and last the CRC-32 of the bytes before it
(``,"crc":N}``), written with a single ``write`` of the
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
from .events import (
    GENESIS,
    Row,
    check_event,
    decode_line,
    encode_line,
    fast_row,
    line_link,
    row_of,
    split_line,
)
from .files import StoreFile, open_file, os_error
from .snapshot import Snapshot, snapshot_from_rows

__all__ = ["JSONLStore"]

#: How the first line of a store begins: its config event.
_MAGIC = b'{"seq":1,"v":2,"type":"config",'
#: How the first line of a format-1 store (speechbandit 0.2, no sequence numbers) begins.
_MAGIC_V1 = b'{"v":1,"type":"config",'


class JSONLStore(Closable):
    """An event log in a ``*.jsonl`` file (see the module docstring).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = JSONLStore(pathlib.Path(tempfile.mkdtemp()) / "log.jsonl")
    >>> store.append([{"v": 2, "type": "arm", "time": 0.0, "robot": "r1", "action": "add",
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
        self._last: tuple[int, bytes] | None = None  # the last record's seq and chain link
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
            where = f"{self._path}:1"
            seq, event = split_line(decode_line(first, where), where)
            event = check_event(event, (str(self._path), 1))
        except CorruptStoreError as exc:
            from .legacy import legacy_error, sniff_format1, sniff_jsonl

            if sniff_jsonl(first):
                raise legacy_error(self._path) from None
            if first.startswith(_MAGIC_V1) and sniff_format1(first):
                raise legacy_error(self._path, release="0.2") from None
            raise CorruptStoreError(f"{self._path} is not a speechbandit ledger ({exc})") from None
        if event["type"] != "config":
            raise CorruptStoreError(f"{self._path}:1: the log does not start with a config event")
        if seq != 1:
            raise CorruptStoreError(f"{self._path}:1: the log starts at record {seq}, not 1")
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
        """(offset, event) per line, in sequence; checkpoints are kept, or popped into
        ``_checkpoint``."""
        self._checkpoint = None
        name = str(self._path)
        expected = 1
        for number, offset, line in self._lines():
            where = f"{name}:{number}"
            seq, event = split_line(decode_line(line, where), where)
            self._check_seq(seq, expected, where)
            expected += 1
            event = check_event(event, (name, number))
            checkpoint = event.get("checkpoint") if keep else event.pop("checkpoint", None)
            if checkpoint is not None:
                self._checkpoint = (offset, checkpoint)
            yield offset, event

    @staticmethod
    def _check_seq(seq: int, expected: int, where: str) -> None:
        if seq != expected:
            if seq < expected:
                problem = f"record {seq} again, or out of order (record {expected} was due)"
            else:
                missing = "record" if seq == expected + 1 else "records"
                span = f"{expected}" if seq == expected + 1 else f"{expected} to {seq - 1}"
                problem = f"record {seq} follows record {expected - 1}: {missing} {span} missing"
            raise CorruptStoreError(f"{where}: {problem} (the log was cut, merged or reordered)")

    def scan(self) -> Iterator[Row]:
        """Every event in order, each checked; a torn last line is skipped with a warning.

        Every line's CRC and sequence number are checked (the sequence must
        run 1, 2, 3... without a gap or a repeat); the hash chain is checked
        from the latest checkpoint on (``verify`` walks all of it). The
        common records go through
        :func:`~speechbandit.ledger.events.fast_row`.
        """
        self._checkpoint = None
        name = str(self._path)
        expected = 1
        previous = b""  # the line before the current one
        tail: list[bytes] = []  # the lines from the one before the latest checkpoint on
        first = 1  # the line number of tail[0]
        for number, offset, line in self._lines():
            row = fast_row(line, offset, expected)
            if row is None:
                where = f"{name}:{number}"
                seq, event = split_line(decode_line(line, where), where)
                self._check_seq(seq, expected, where)
                event = check_event(event, (name, number))
                checkpoint = event.pop("checkpoint", None)
                if checkpoint is not None:
                    self._checkpoint = (offset, checkpoint)
                row = row_of(offset, event, checkpoint is not None)
                if checkpoint is not None and number > 1:
                    tail, first = [previous], number - 1
            tail.append(line)
            previous = line
            expected += 1
            yield row
        self._last = self._check_chain(tail, first, expected - 1)

    def _check_chain(self, lines: list[bytes], first: int, count: int) -> tuple[int, bytes] | None:
        """Check the chain over ``lines`` (from line ``first``, the one before the checkpoint)."""
        if not lines:
            return None
        name = str(self._path)
        if first == 1:
            link = GENESIS
        else:  # the line before the checkpoint: its own link is where the chain resumes
            start = lines[0]
            link = bytes.fromhex(start[start.rfind(b',"chain":"') + 10 :][:16].decode("ascii"))
            lines, first = lines[1:], first + 1
        for number, line in enumerate(lines, start=first):
            link = line_link(line, link, f"{name}:{number}")
        return count, link

    def verify(self) -> tuple[int, bytes]:
        """Walk the whole log: every record's CRC, sequence number, chain link and fields.

        Returns the number of records and the chain head (the last link).
        Raises CorruptStoreError naming the first line that fails.
        """
        name = str(self._path)
        link = GENESIS
        expected = 1
        for number, _offset, line in self._lines():
            where = f"{name}:{number}"
            seq, event = split_line(decode_line(line, where), where)
            self._check_seq(seq, expected, where)
            check_event(event, (name, number))
            link = line_link(line, link, where)
            expected += 1
        return expected - 1, link

    def _head(self) -> tuple[int, bytes]:
        """The last whole record's sequence number and chain link (read from the file once)."""
        if self._last is not None:
            return self._last
        fd = self._fd()
        end = self._torn_end if self._torn_end is not None else os.fstat(fd).st_size
        if end == 0:
            return 0, GENESIS
        start, chunk = end - 1, 1 << 16
        while start > 0:  # back to the newline before the last whole line
            low = max(start - chunk, 0)
            newline = os.pread(fd, start - low, low).rfind(b"\n")
            if newline >= 0:
                start = low + newline + 1
                break
            start = low
        line = os.pread(fd, end - start, start)
        where = f"{self._path} at byte {start}"
        event = decode_line(line, where)
        stored = event.get("chain")
        seq, _ = split_line(event, where)
        assert isinstance(stored, str)
        try:
            link = bytes.fromhex(stored)
        except ValueError:
            raise CorruptStoreError(f"{where}: a malformed chain link") from None
        return seq, link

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
        _, event = split_line(decode_line(line, where), where)
        event = check_event(event, where)
        event.pop("checkpoint", None)
        return event

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Write the events as lines with one write, then fsync; on failure, none stays."""
        if self._readonly:
            raise ReadOnlyError(f"{self._path} was opened read-only")
        fd = self._fd()
        seq, link = self._head()
        lines = []
        for event in events:
            seq += 1
            line, link = encode_line(event, seq, link)
            lines.append(line)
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
        self._last = (seq, link)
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
