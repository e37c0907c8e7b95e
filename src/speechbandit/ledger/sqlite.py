"""The SQLite store (the default, ``*.db``): WAL, ``synchronous=FULL``, one transaction per call.

Each event is a row of ``events`` holding the columns replay needs, its
whole JSON in ``bodies`` and, if it has one, its policy checkpoint in
``checkpoints``: inserts in one transaction. Every row carries a CRC-32 of
its values, so a damaged byte is a :class:`CorruptStoreError`, not a changed
reward. Rebuilding a learner scans only the compact ``events`` table and
parses no JSON but the latest checkpoint's, the few config and arm events,
and the decisions logged after that checkpoint.

The file is recognised before anything is written to it: an SQLite header
(in WAL mode) with the ledger's ``application_id``, or an empty file (a new
store, created by its first append: the header, then the schema and the
first events in one transaction; a file holding only that header is new
too). Any SQLite error, on opening or later, becomes a
:class:`CorruptStoreError` (or :class:`StoreWriteError` when the disk is
full) naming the store.
"""

from __future__ import annotations

import itertools
import operator
import os
import sqlite3
import urllib.parse
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

from .errors import (
    CorruptStoreError,
    LedgerClosedError,
    LedgerError,
    ReadOnlyError,
    StoreWriteError,
)
from .events import FORMAT, KINDS, Row, check_event, dumps, loads, row_crc
from .files import StoreFile, open_file
from .lock import hold_file, release_file
from .snapshot import Snapshot, snapshot_from_rows

__all__ = ["APPLICATION_ID", "SQLiteStore"]

#: ``PRAGMA application_id`` of a ledger ("SBLG"), at byte 68 of the file.
APPLICATION_ID: Final = 0x53424C47
#: The schema's version in ``meta``.
SCHEMA: Final = "2"
_HEADER: Final = b"SQLite format 3\x00"

_SCHEMA = f"""
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE events (
    seq INTEGER PRIMARY KEY,
    type TEXT NOT NULL,
    time REAL NOT NULL,
    decision TEXT,
    arm TEXT,
    signal TEXT,
    value REAL,
    source TEXT,
    learn INTEGER NOT NULL,
    outcome TEXT,
    checkpointed INTEGER NOT NULL,
    crc INTEGER NOT NULL
);
CREATE TABLE bodies (seq INTEGER PRIMARY KEY, body TEXT NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE checkpoints (seq INTEGER PRIMARY KEY, state TEXT NOT NULL, crc INTEGER NOT NULL);
INSERT INTO meta VALUES ('format', '{FORMAT}'), ('schema', '{SCHEMA}');
"""

_INSERT = (
    "INSERT INTO events (type, time, decision, arm, signal, value, source, learn, outcome,"
    " checkpointed, crc) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)


#: What SQLite raises for a damaged file (a text cell that is not UTF-8 raises the second).
_ERRORS: Final = (sqlite3.Error, UnicodeDecodeError)
_HASHED: Final = operator.itemgetter(slice(1, 12))
_CRC: Final = operator.itemgetter(12)
_ROW: Final = operator.itemgetter(slice(0, 12))


def _text_crc(text: str) -> int:
    return row_crc((text,))


class SQLiteStore:
    """An event log in an SQLite database (see the module docstring).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = SQLiteStore(pathlib.Path(tempfile.mkdtemp()) / "log.db")
    >>> store.append([{"v": 1, "type": "arm", "time": 0.0, "robot": "r1", "action": "add",
    ...                "arm": "SC", "arm_spec": {}, "checkpoint": {"x": 1}}])
    [1]
    >>> store.checkpoint()
    (1, {'x': 1})
    >>> store.close()
    """

    def __init__(self, path: Path, *, readonly: bool = False, create: bool = True) -> None:
        self._file: StoreFile | None = open_file(Path(path), readonly=readonly, create=create)
        self._path = self._file.path
        self._key = self._file.key
        self._created = self._file.created
        self._readonly = readonly
        self._connection: sqlite3.Connection | None = None
        self._held = False
        self._appended = False
        try:
            self._is_new = self._recognise()
            self._connect()
        except BaseException:
            self.close()
            raise

    def _recognise(self) -> bool:
        """Whether the file is empty (new); CorruptStoreError unless it is a ledger."""
        assert self._file is not None
        header = self._header = os.pread(self._file.fd, 100, 0)
        self._size = os.fstat(self._file.fd).st_size
        if not header:
            return True
        if len(header) < 100 or not header.startswith(_HEADER):
            raise CorruptStoreError(
                f"{self._path} is not a readable SQLite store (no SQLite header), "
                "so not a speechbandit ledger"
            )
        if int.from_bytes(header[68:72], "big") != APPLICATION_ID:
            from .legacy import legacy_error, sniff_sqlite

            if sniff_sqlite(self._path):
                raise legacy_error(self._path)
            raise CorruptStoreError(
                f"{self._path} is an SQLite database but not a speechbandit ledger "
                f"(application_id {int.from_bytes(header[68:72], 'big'):#x})"
            )
        if header[18:20] != b"\x02\x02":
            raise CorruptStoreError(f"{self._path}: its header is damaged (not in WAL mode)")
        return False

    def _connect(self) -> None:
        uri = "file:" + urllib.parse.quote(str(self._path)) + "?mode=rw"
        # Not mode=ro for readers: after a writer crashed, the first reader may
        # have to recover the WAL index, which needs write access to the -shm
        # file. query_only keeps a reader from changing the database.
        try:
            connection = sqlite3.connect(
                uri, uri=True, isolation_level=None, check_same_thread=False
            )
        except _ERRORS as exc:
            raise self._error(exc, "open") from None
        hold_file(self._key)
        self._held = True
        self._connection = connection
        try:
            if self._readonly:
                connection.execute("PRAGMA query_only=ON")
            else:
                connection.execute("PRAGMA synchronous=FULL")
            if not self._is_new:
                tables = connection.execute("SELECT count(*) FROM sqlite_master").fetchone()[0]
                page = int.from_bytes(self._header[16:18], "big")
                page = 65536 if page == 1 else page
                if tables == 0 and self._size == page:
                    self._is_new = True  # its creation was cut short before the first commit
                else:
                    self._check_meta(connection)
        except _ERRORS as exc:
            raise self._error(exc, "open") from None

    def _check_meta(self, db: sqlite3.Connection) -> None:
        try:
            meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.OperationalError:  # no meta table
            meta = {}
        if meta.get("format") != FORMAT:
            raise CorruptStoreError(f"{self._path} is not a speechbandit ledger: {meta!r:.80}")
        if meta.get("schema") != SCHEMA:
            raise CorruptStoreError(
                f"{self._path} has ledger schema {meta.get('schema')!r}; "
                f"this speechbandit reads schema {SCHEMA}"
            )

    def _error(self, exc: Exception, doing: str) -> LedgerError:
        code = getattr(exc, "sqlite_errorcode", None)
        if code == sqlite3.SQLITE_FULL:
            return StoreWriteError(
                f"{self._path}: cannot {doing}: the disk is full ({exc}); nothing was kept"
            )
        if code in (sqlite3.SQLITE_BUSY, sqlite3.SQLITE_LOCKED):
            return LedgerError(f"{self._path}: cannot {doing}: the database is busy ({exc})")
        if code == sqlite3.SQLITE_IOERR and doing == "write":
            return StoreWriteError(f"{self._path}: cannot {doing}: {exc}; nothing was kept")
        return CorruptStoreError(f"{self._path}: cannot {doing} the store: {exc}")

    def _db(self) -> sqlite3.Connection:
        if self._connection is None:
            raise LedgerClosedError(f"{self._path} is closed")
        return self._connection

    @property
    def path(self) -> Path:
        """The database file (symlinks resolved)."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether appending is refused."""
        return self._readonly

    @property
    def is_new(self) -> bool:
        """Whether the file holds no ledger yet."""
        return self._is_new and not self._appended

    # -- writing ---------------------------------------------------------------

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Insert the events in one transaction; it commits durably (``synchronous=FULL``)."""
        if self._readonly:
            raise ReadOnlyError(f"{self._path} was opened read-only")
        db = self._db()
        prepared = [self._prepare(event) for event in events]  # encode before touching the disk
        new = self.is_new
        try:
            if new:  # the header first: WAL, and the id that says the file is a ledger
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                db.execute("PRAGMA journal_mode=WAL")
            db.execute("BEGIN IMMEDIATE")
            if new:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
            seqs = [self._insert(db, *item) for item in prepared]
            db.execute("COMMIT")
        except _ERRORS as exc:
            if db.in_transaction:
                try:
                    db.execute("ROLLBACK")
                except sqlite3.Error:
                    self.close()
            raise self._error(exc, "write") from None
        except BaseException:
            if db.in_transaction:
                db.execute("ROLLBACK")
            raise
        self._appended = True
        return seqs

    @staticmethod
    def _prepare(event: Mapping[str, Any]) -> tuple[tuple[Any, ...], str, str | None]:
        """The ``events`` row (its CRC last), the body and the checkpoint, as SQL values."""
        kind = event["type"]
        value = event.get("value")
        checkpoint = event.get("checkpoint")
        values = (
            float(event["time"]),
            event.get("id"),
            event.get("arm"),
            event["learn_from"] if kind == "decision" else event.get("signal"),
            None if value is None else float(value),
            event.get("source"),
            int(bool(event.get("learn", False))),
            event.get("outcome"),
        )
        carries = int(checkpoint is not None)
        # The CRC covers the row as the snapshot query returns it (see _table).
        crc = row_crc((KINDS[kind], *values, None, carries))
        body = dumps({key: item for key, item in event.items() if key != "checkpoint"})
        return (
            (kind, *values, carries, crc),
            body,
            None if checkpoint is None else dumps(checkpoint),
        )

    @staticmethod
    def _insert(
        db: sqlite3.Connection, row: tuple[Any, ...], body: str, checkpoint: str | None
    ) -> int:
        seq = db.execute(_INSERT, row).lastrowid
        assert seq is not None
        db.execute("INSERT INTO bodies VALUES (?, ?, ?)", (seq, body, _text_crc(body)))
        if checkpoint is not None:
            db.execute(
                "INSERT INTO checkpoints VALUES (?, ?, ?)", (seq, checkpoint, _text_crc(checkpoint))
            )
        return seq

    # -- reading ---------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """The ledger's state, from one pass over the ``events`` table in one read transaction."""
        if self.is_new:
            return Snapshot()
        db = self._db()
        try:
            db.execute("BEGIN")
            try:
                checkpoint = self._checkpoint(db)
                return snapshot_from_rows(self._table(db), self.where, lambda: checkpoint)
            finally:
                db.execute("COMMIT")
        except _ERRORS as exc:
            raise self._error(exc, "read") from None

    def _table(self, db: sqlite3.Connection) -> Iterable[Row]:
        """Every event as a :data:`Row`, each row's CRC checked, in log order.

        The query returns the rows in the Row's layout and the checksums are
        compared by C-level iteration (``map``), so a million rows cost no
        Python loop here; the one loop over them is the snapshot's.
        """
        codes = " ".join(f"WHEN '{name}' THEN {code}" for name, code in KINDS.items())
        rows = db.execute(
            f"SELECT seq, CASE type {codes} END, time, decision, arm, signal, value, source,"
            " learn, outcome, NULL, checkpointed, crc FROM events ORDER BY seq"
        ).fetchall()
        computed = map(zlib.crc32, map(str.encode, map(repr, map(_HASHED, rows))))
        bad = next(itertools.compress(rows, map(operator.ne, computed, map(_CRC, rows))), None)
        if bad is not None:
            raise CorruptStoreError(f"{self.where(bad[0])}: the row's checksum does not match")
        for index in [i for i, row in enumerate(rows) if row[1] in (3, 4)]:
            seq = rows[index][0]  # config and arm events: their whole JSON
            body = self.event(seq)
            if KINDS[body["type"]] != rows[index][1]:
                raise CorruptStoreError(f"{self.where(seq)}: its body is of another event")
            rows[index] = (*rows[index][:10], body, rows[index][11])
        return map(_ROW, rows)

    def checkpoint(self) -> tuple[int, dict[str, Any]] | None:
        """The latest checkpoint and its event's row number."""
        try:
            return self._checkpoint(self._db())
        except _ERRORS as exc:
            raise self._error(exc, "read") from None

    def _checkpoint(self, db: sqlite3.Connection) -> tuple[int, dict[str, Any]] | None:
        row = db.execute(
            "SELECT seq, state, crc FROM checkpoints ORDER BY seq DESC LIMIT 1"
        ).fetchone()
        if row is None:
            return None
        if type(row[0]) is not int:
            raise CorruptStoreError(f"{self._path}: a checkpoint's row number is damaged")
        state = self._parse(row[0], row[1], row[2], "checkpoint")
        if not isinstance(state, dict):
            raise CorruptStoreError(f"{self._path} checkpoint {row[0]}: not a JSON object")
        return int(row[0]), state

    def _parse(self, seq: int, text: object, crc: object, what: str = "event") -> Any:
        where = f"{self._path} {what} {seq}"
        if not isinstance(text, str) or _text_crc(text) != crc:
            raise CorruptStoreError(f"{where}: the record's checksum does not match (damaged)")
        return loads(text, where)

    def where(self, seq: int) -> str:
        """``file event N``: the event's sequence number in the log table."""
        return f"{self._path} event {seq}"

    def event(self, seq: int) -> dict[str, Any]:
        """The whole event ``seq``."""
        try:
            row = (
                self._db().execute("SELECT body, crc FROM bodies WHERE seq = ?", (seq,)).fetchone()
            )
        except _ERRORS as exc:
            raise self._error(exc, "read") from None
        if row is None:
            raise CorruptStoreError(f"{self._path} has no event {seq}")
        return check_event(self._parse(seq, row[0], row[1]), self.where(seq))

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its row number, in order (with its checkpoint, if asked)."""
        if self.is_new:
            return
        query = (
            "SELECT b.seq, b.body, b.crc, c.state, c.crc FROM bodies AS b"
            " LEFT JOIN checkpoints AS c ON c.seq = b.seq ORDER BY b.seq"
            if checkpoints
            else "SELECT seq, body, crc, NULL, NULL FROM bodies ORDER BY seq"
        )
        try:
            for seq, body, crc, state, state_crc in self._db().execute(query):
                event = check_event(self._parse(seq, body, crc), self.where(seq))
                if state is not None:
                    event["checkpoint"] = self._parse(seq, state, state_crc, "checkpoint")
                yield seq, event
        except _ERRORS as exc:
            raise self._error(exc, "read") from None

    # -- closing ---------------------------------------------------------------

    def discard(self) -> None:
        """Close; remove the file if this store created it and wrote nothing."""
        remove = self._created and not self._appended
        self.close()
        if remove:
            os.unlink(self._path)

    def close(self) -> None:
        """Close the connection, then release the lock (idempotent), the lock in any case."""
        try:
            if self._connection is not None:
                connection, self._connection = self._connection, None
                connection.close()
        finally:
            if self._held:
                self._held = False
                release_file(self._key)
            if self._file is not None:
                file, self._file = self._file, None
                file.close()
