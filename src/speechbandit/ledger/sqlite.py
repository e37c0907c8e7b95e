"""The SQLite store (the default, ``*.db``): WAL, ``synchronous=FULL``, one transaction per call.

Each event is a row of ``events`` (its row id the sequence number) holding
the columns replay needs, its hash-chain link and a CRC-32 of its values,
its whole JSON in ``bodies`` and, if it has one, its policy checkpoint in
``checkpoints`` with the count and chain head there: inserts in one
transaction. Opening checks the whole log's continuity by aggregate queries,
checks the rows from the latest checkpoint on one by one, builds the state
before it by a few scans (:meth:`SQLiteStore._prefix`), and parses no JSON
but the latest checkpoint's, the config and arm events, and the decisions
replayed after that checkpoint; :meth:`SQLiteStore.verify` checks everything.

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

from ..closable import Closable
from ..errors import ClosedError, CorruptStoreError, LedgerError, ReadOnlyError, StoreWriteError
from .events import (
    ARM,
    CONFIG,
    FORMAT,
    GENESIS,
    KINDS,
    Row,
    chain_of,
    check_event,
    encode_event,
    loads,
    row_crc,
    row_link,
    row_values,
    strict_dumps,
    text_crc,
)
from .files import StoreFile, open_file
from .lock import hold_file, release_file
from .snapshot import Pending, Prefix, Snapshot, _record, snapshot_from_rows

__all__ = ["APPLICATION_ID", "SQLiteStore"]

#: ``PRAGMA application_id`` of a ledger ("SBLG"), at byte 68 of the file.
APPLICATION_ID: Final = 0x53424C47
#: The schema's version in ``meta`` (2: speechbandit 0.2, no chain; read by the upgrade).
SCHEMA: Final = "3"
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
    chain INTEGER NOT NULL,
    crc INTEGER NOT NULL
);
CREATE TABLE bodies (seq INTEGER PRIMARY KEY, body TEXT NOT NULL, crc INTEGER NOT NULL);
CREATE TABLE checkpoints (
    seq INTEGER PRIMARY KEY,
    state TEXT NOT NULL,
    count INTEGER NOT NULL,
    head INTEGER NOT NULL,
    crc INTEGER NOT NULL
);
INSERT INTO meta VALUES ('format', '{FORMAT}'), ('schema', '{SCHEMA}');
"""

_INSERT = (
    "INSERT INTO events (seq, type, time, decision, arm, signal, value, source, learn, outcome,"
    " checkpointed, chain, crc) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
_TYPES: Final = {code: name for name, code in KINDS.items()}


#: What SQLite raises for a damaged file (a text cell that is not UTF-8 raises the second).
_ERRORS: Final = (sqlite3.Error, UnicodeDecodeError)
_HASHED: Final = operator.itemgetter(slice(0, 13))
_CRC: Final = operator.itemgetter(13)
_ROW: Final = operator.itemgetter(slice(0, 12))
_SIGNED: Final = {"byteorder": "big", "signed": True}


def _link_int(link: bytes) -> int:
    return int.from_bytes(link, **_SIGNED)  # type: ignore[arg-type]


def _int_link(value: int) -> bytes:
    return value.to_bytes(8, **_SIGNED)  # type: ignore[arg-type]


class SQLiteStore(Closable):
    """An event log in an SQLite database (see the module docstring).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = SQLiteStore(pathlib.Path(tempfile.mkdtemp()) / "log.db")
    >>> store.append([{"v": 2, "type": "arm", "time": 0.0, "robot": "r1", "action": "add",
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
        self._last: tuple[int, bytes] | None = None  # the last row's seq and chain link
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
        if meta.get("schema") == "2":
            from .legacy import legacy_error

            raise legacy_error(self._path, release="0.2")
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
            raise ClosedError(f"{self._path} is closed", component="ledger")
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
        new = self.is_new
        seq, link = (0, GENESIS) if new else self._head(db)
        rows = []
        for event in events:  # encode before touching the disk
            seq += 1
            row, link = self._prepare(seq, link, event)
            rows.append(row)
        try:
            if new:  # the header first: WAL, and the id that says the file is a ledger
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                db.execute("PRAGMA journal_mode=WAL")
            db.execute("BEGIN IMMEDIATE")
            if new:
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
            for row, body, checkpoint in rows:
                db.execute(_INSERT, row)
                db.execute("INSERT INTO bodies VALUES (?, ?, ?)", body)
                if checkpoint is not None:
                    db.execute("INSERT INTO checkpoints VALUES (?, ?, ?, ?, ?)", checkpoint)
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
        self._last = (seq, link)
        return [row[0] for row, _, _ in rows]

    def _head(self, db: sqlite3.Connection) -> tuple[int, bytes]:
        """The last row's sequence number and chain link (read once, then kept)."""
        if self._last is None:
            try:
                row = db.execute(
                    "SELECT seq, chain FROM events ORDER BY seq DESC LIMIT 1"
                ).fetchone()
            except _ERRORS as exc:
                raise self._error(exc, "read") from None
            if row is None:
                self._last = (0, GENESIS)
            elif type(row[0]) is not int or type(row[1]) is not int:
                raise CorruptStoreError(f"{self._path}: the last event's row is damaged")
            else:
                self._last = (row[0], _int_link(row[1]))
        return self._last

    @staticmethod
    def _prepare(
        seq: int, previous: bytes, event: Mapping[str, Any]
    ) -> tuple[tuple[tuple[Any, ...], tuple[Any, ...], tuple[Any, ...] | None], bytes]:
        """The rows of one event (events, bodies, checkpoints) as SQL values, and its link."""
        checkpoint = event.get("checkpoint")
        values = row_values(seq, event)
        if checkpoint is None:
            body, state, state_crc = encode_event(event), None, 0
        else:
            body = encode_event({key: item for key, item in event.items() if key != "checkpoint"})
            state = strict_dumps(checkpoint)
            state_crc = text_crc(seq, state)
        body_crc = text_crc(seq, body)
        text = repr(values).encode("utf-8")
        link = chain_of(previous, b"%s|%d|%d" % (text, body_crc, state_crc))  # row_link
        head = _link_int(link)
        # The CRC covers the row as the snapshot query returns it (see _table):
        # row_crc((*values, head)), from the repr made once.
        crc = zlib.crc32(b"%s, %d)" % (text[:-1], head))
        stored = None
        if state is not None:
            stored = (seq, state.decode("utf-8"), seq, head, row_crc((seq, state_crc, seq, head)))
        row = (seq, event["type"], *values[2:10], values[11], head, crc)
        return (row, (seq, body.decode("utf-8"), body_crc), stored), link

    # -- reading ---------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """The ledger's state, from one pass over the ``events`` table in one read transaction.

        The whole log's continuity is checked by a few aggregate queries
        (row counts and sequence range of every table against each other and
        the latest checkpoint's count and chain head); the rows after that
        checkpoint have their CRCs and chain links checked. :meth:`verify`
        checks every record.
        """
        if self.is_new:
            return Snapshot()
        db = self._db()
        try:
            db.execute("BEGIN")
            try:
                checkpoint = self._checkpoint(db)
                if checkpoint is None:
                    self._continuity(db)
                    raise CorruptStoreError(f"{self._path}: the log holds no policy checkpoint")
                rows = self._table(db, checkpoint)
                prefix = self._prefix(db, checkpoint[0])
                return snapshot_from_rows(rows, self.where, lambda: checkpoint[:2], prefix)
            finally:
                db.execute("COMMIT")
        except _ERRORS as exc:
            raise self._error(exc, "read") from None

    def _continuity(self, db: sqlite3.Connection) -> int:
        """The number of events; CorruptStoreError naming a missing or extra record."""
        count, low, high = db.execute(
            "SELECT count(*), coalesce(min(seq), 1), coalesce(max(seq), 0) FROM events"
        ).fetchone()
        if (low, high) != (1, count):
            if low != 1:
                raise CorruptStoreError(
                    f"{self._path}: records 1 to {low - 1} are missing (the log starts at {low})"
                )
            after = db.execute(
                "SELECT seq FROM events AS e WHERE seq > 1 AND NOT EXISTS"
                " (SELECT 1 FROM events WHERE seq = e.seq - 1) ORDER BY seq LIMIT 1"
            ).fetchone()[0]
            before = db.execute("SELECT max(seq) FROM events WHERE seq < ?", (after,)).fetchone()[0]
            span = f"{before + 1}" if after == before + 2 else f"{before + 1} to {after - 1}"
            raise CorruptStoreError(
                f"{self.where(after)}: record {after} follows record {before}: "
                f"record(s) {span} missing"
            )
        bodies, last = db.execute("SELECT count(*), coalesce(max(seq), 0) FROM bodies").fetchone()
        if (bodies, last) != (count, high):
            missing = db.execute(
                "SELECT seq FROM events WHERE seq NOT IN (SELECT seq FROM bodies) LIMIT 1"
            ).fetchone()
            if missing is not None:
                raise CorruptStoreError(f"{self.where(missing[0])}: its body is missing")
            raise CorruptStoreError(
                f"{self._path}: {bodies} bodies for {count} events (a body without its event)"
            )
        return int(count)

    def _table(
        self, db: sqlite3.Connection, checkpoint: tuple[int, dict[str, Any], int, int]
    ) -> Iterable[Row]:
        """The events from the latest checkpoint on as :data:`Row` s, each one checked.

        The whole table's continuity and checkpoint count are checked by
        aggregate queries; these rows' CRCs and chain links one by one.
        """
        count = self._continuity(db)
        seq, _state, head, state_crc = checkpoint
        codes = " ".join(f"WHEN '{name}' THEN {code}" for name, code in KINDS.items())
        rows = db.execute(
            f"SELECT seq, CASE type {codes} END, time, decision, arm, signal, value, source,"
            " learn, outcome, NULL, checkpointed, chain, crc FROM events WHERE seq >= ?"
            " ORDER BY seq",
            (seq - 1,),
        ).fetchall()
        if not rows or rows[-1][0] != count or len(rows) != count - seq + 1 + (seq > 1):
            raise CorruptStoreError(f"{self._path}: the events table changed while read")
        carriers = db.execute("SELECT count(*) FROM events WHERE checkpointed").fetchone()[0]
        stored = db.execute("SELECT count(*) FROM checkpoints").fetchone()[0]
        if carriers != stored:
            raise CorruptStoreError(
                f"{self._path}: {carriers} events carry a checkpoint, {stored} checkpoints stored"
            )
        previous = rows.pop(0)[12] if seq > 1 else None
        self._check_rows(db, rows, previous, state_crc)
        if rows[0][12] != head:
            raise CorruptStoreError(
                f"{self.where(seq)}: its chain link is not the head its checkpoint recorded"
            )
        last = rows[-1]
        self._last = (last[0], _int_link(last[12]))
        for index in [i for i, row in enumerate(rows) if row[1] in (CONFIG, ARM)]:
            number = rows[index][0]  # config and arm events: their whole JSON (not fleet ones)
            body = self.event(number)
            if KINDS[body["type"]] != rows[index][1]:
                raise CorruptStoreError(f"{self.where(number)}: its body is of another event")
            rows[index] = (*rows[index][:10], body, rows[index][11])
        return map(_ROW, rows)

    def _prefix(self, db: sqlite3.Connection, before: int) -> Prefix:
        """The state of the events before ``before`` (the latest checkpoint), by SQL scans.

        No Python loop over decisions: their index and arms are dicts made
        from cursors in C, pending decisions an anti-join; the rewards are the
        one loop. Their rows' checksums and the whole-log checks are
        :meth:`verify`'s; opening checked the table's continuity.
        """
        snapshot = Snapshot()
        if before <= 1:
            return Prefix(snapshot, {}, None)
        where = (before,)
        decided = db.execute(
            "SELECT decision, seq, arm FROM events WHERE type = 'decision' AND seq < ?"
            " ORDER BY seq",
            where,
        ).fetchall()
        ids, seqs, names = zip(*decided, strict=True) if decided else ((), (), ())
        snapshot.decisions = dict(zip(ids, seqs, strict=True))
        arms = dict(zip(ids, names, strict=True))
        snapshot.expired = dict(
            db.execute(
                "SELECT decision, outcome FROM events WHERE type = 'expiry' AND seq < ?"
                " ORDER BY seq",
                where,
            )
        )
        rewards = snapshot.rewards
        for did, signal, value, source, at in db.execute(
            "SELECT decision, signal, value, source, time FROM events"
            " WHERE type = 'reward' AND seq < ? ORDER BY seq",
            where,
        ):
            entry = rewards.get(did)
            if entry is None:
                rewards[did] = {signal: _record((value, source, at))}
            elif signal not in entry:  # a repeat is read once, as the whole-log pass reads it
                entry[signal] = _record((value, source, at))
        snapshot.signals = {signal for entry in rewards.values() for signal in entry}
        snapshot.pending = {
            did: Pending(arm, at, condition, seq)
            for did, arm, at, condition, seq in db.execute(
                "SELECT decision, arm, time, signal, seq FROM events AS d"
                " WHERE type = 'decision' AND seq < ?1"
                " AND decision NOT IN (SELECT decision FROM events"
                "  WHERE type = 'expiry' AND seq < ?1)"
                " AND decision NOT IN (SELECT decision FROM events"
                "  WHERE type = 'reward' AND learn AND seq < ?1)"
                " AND (decision, signal) NOT IN (SELECT decision, signal FROM events"
                "  WHERE type = 'reward' AND seq < ?1)"
                " ORDER BY seq",
                where,
            )
        }
        config = db.execute(
            "SELECT max(seq) FROM events WHERE type = 'config' AND seq < ?", where
        ).fetchone()[0]
        if config is None:
            raise CorruptStoreError(f"{self._path}: the log does not start with a config event")
        snapshot.config = self.event(config)
        return Prefix(snapshot, arms, snapshot.config["learn_from"])

    def _check_rows(
        self,
        db: sqlite3.Connection,
        rows: list[tuple[Any, ...]],
        previous: int | None,
        state_crc: int,
    ) -> None:
        """The CRCs and chain links of ``rows`` (consecutive, the first one the checkpoint's)."""
        computed = map(zlib.crc32, map(str.encode, map(repr, map(_HASHED, rows))))
        bad = next(itertools.compress(rows, map(operator.ne, computed, map(_CRC, rows))), None)
        if bad is not None:
            raise CorruptStoreError(f"{self.where(bad[0])}: the row's checksum does not match")
        crcs = dict(db.execute("SELECT seq, crc FROM bodies WHERE seq >= ?", (rows[0][0],)))
        link = GENESIS if previous is None else _int_link(previous)
        for row in rows:
            body_crc = crcs.get(row[0], -1)  # a damaged cell may read NULL: the chain breaks
            link = row_link(link, row[:12], body_crc if type(body_crc) is int else -1, state_crc)
            state_crc = 0
            if _link_int(link) != row[12]:
                raise CorruptStoreError(
                    f"{self.where(row[0])}: the hash chain breaks here (a record was removed, "
                    "reordered, repeated or changed)"
                )

    def verify(self) -> tuple[int, bytes]:
        """Walk the whole log: every row's CRC, sequence number, chain link, body and checkpoint.

        Returns the number of records and the chain head (the last link).
        Raises CorruptStoreError naming the first record that fails.
        """
        if self.is_new:
            return 0, GENESIS
        db = self._db()
        codes = " ".join(f"WHEN '{name}' THEN {code}" for name, code in KINDS.items())
        link, expected = GENESIS, 1
        try:
            db.execute("BEGIN")
            try:
                count = self._continuity(db)
                stored = db.execute("SELECT count(*) FROM checkpoints").fetchone()[0]
                carriers = 0
                rows = db.execute(
                    f"SELECT e.seq, CASE e.type {codes} END, e.time, e.decision, e.arm,"
                    " e.signal, e.value, e.source, e.learn, e.outcome, NULL, e.checkpointed,"
                    " e.chain, e.crc, b.body, b.crc, c.state, c.count, c.head, c.crc"
                    " FROM events AS e LEFT JOIN bodies AS b ON b.seq = e.seq"
                    " LEFT JOIN checkpoints AS c ON c.seq = e.seq ORDER BY e.seq"
                )
                for row in rows:
                    link = self._verify_row(row, expected, link)
                    carriers += row[16] is not None
                    expected += 1
                if expected - 1 != count or carriers != stored:
                    raise CorruptStoreError(
                        f"{self._path}: a checkpoint without its event, or the log changed"
                    )
            finally:
                db.execute("COMMIT")
        except _ERRORS as exc:
            raise self._error(exc, "read") from None
        return count, link

    def _verify_row(self, row: tuple[Any, ...], expected: int, previous: bytes) -> bytes:
        seq = row[0]
        where = self.where(seq)
        if seq != expected:
            raise CorruptStoreError(f"{where}: record {seq} where record {expected} was due")
        if row_crc(row[:13]) != row[13]:
            raise CorruptStoreError(f"{where}: the row's checksum does not match")
        body, body_crc, state, count, head, state_row_crc = row[14:]
        event = self._parse(seq, body, body_crc)
        check_event(event, where)
        state_crc = 0
        if state is not None or row[11]:
            if not isinstance(state, str):
                raise CorruptStoreError(f"{where}: its checkpoint is missing")
            state_crc = text_crc(seq, state.encode("utf-8"))
            if row_crc((seq, state_crc, count, head)) != state_row_crc:
                raise CorruptStoreError(f"{where}: the checkpoint's checksum does not match")
            if count != seq or head != row[12]:
                raise CorruptStoreError(f"{where}: the checkpoint's count or chain head is wrong")
            loads(state, f"{where} checkpoint")
            event["checkpoint"] = True
        if row_values(seq, event) != row[:12]:
            raise CorruptStoreError(f"{where}: the row and its body disagree")
        link = row_link(previous, row[:12], body_crc, state_crc)
        if _link_int(link) != row[12]:
            raise CorruptStoreError(
                f"{where}: the hash chain breaks here (a record before it was removed, "
                "reordered, repeated or changed)"
            )
        return link

    def checkpoint(self) -> tuple[int, dict[str, Any]] | None:
        """The latest checkpoint and its event's row number."""
        try:
            found = self._checkpoint(self._db())
        except _ERRORS as exc:
            raise self._error(exc, "read") from None
        return None if found is None else found[:2]

    def _checkpoint(self, db: sqlite3.Connection) -> tuple[int, dict[str, Any], int, int] | None:
        """The latest checkpoint: its seq, state, the chain head there and the state's CRC."""
        row = db.execute(
            "SELECT seq, state, count, head, crc FROM checkpoints ORDER BY seq DESC LIMIT 1"
        ).fetchone()
        if row is None:
            return None
        seq, text, count, head, crc = row
        if type(seq) is not int or not isinstance(text, str):
            raise CorruptStoreError(f"{self._path}: a checkpoint's row is damaged")
        state_crc = text_crc(seq, text.encode("utf-8"))
        if row_crc((seq, state_crc, count, head)) != crc or count != seq:
            where = f"{self._path} checkpoint {seq}"
            raise CorruptStoreError(f"{where}: the record's checksum does not match (damaged)")
        state = loads(text, f"{self._path} checkpoint {seq}")
        if not isinstance(state, dict):
            raise CorruptStoreError(f"{self._path} checkpoint {seq}: not a JSON object")
        return seq, state, head, state_crc

    def _parse(self, seq: int, text: object, crc: object, what: str = "event") -> Any:
        where = f"{self._path} {what} {seq}"
        if not isinstance(text, str) or text_crc(seq, text.encode("utf-8")) != crc:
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
            "SELECT b.seq, b.body, b.crc, c.state, c.count, c.head, c.crc FROM bodies AS b"
            " LEFT JOIN checkpoints AS c ON c.seq = b.seq ORDER BY b.seq"
            if checkpoints
            else "SELECT seq, body, crc, NULL, NULL, NULL, NULL FROM bodies ORDER BY seq"
        )
        try:
            for seq, body, crc, state, count, head, state_crc in self._db().execute(query):
                event = check_event(self._parse(seq, body, crc), self.where(seq))
                if state is not None:
                    where = f"{self._path} checkpoint {seq}"
                    text = state.encode("utf-8") if isinstance(state, str) else b""
                    if row_crc((seq, text_crc(seq, text), count, head)) != state_crc:
                        raise CorruptStoreError(f"{where}: the record's checksum does not match")
                    event["checkpoint"] = loads(text, where)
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
