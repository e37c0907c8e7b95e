"""The SQLite store (the default, ``*.db``): WAL, ``synchronous=FULL``, one transaction per call.

Events are rows of ``events``; the columns replay needs are stored beside
the whole event (JSON, in ``body``), so rebuilding a learner reads no JSON
but the latest checkpoint's. Checkpoints live in their own table, written in
the same transaction as their event, so scanning the log stays compact.
"""

from __future__ import annotations

import json
import sqlite3
import urllib.parse
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import CorruptStoreError, LedgerClosedError, ReadOnlyError
from .events import FORMAT, VERSION, Row, check_event
from .store import WriterLock

__all__ = ["SQLiteStore"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY,
    v INTEGER NOT NULL,
    type TEXT NOT NULL,
    time REAL NOT NULL,
    robot TEXT NOT NULL,
    decision TEXT,
    arm TEXT,
    signal TEXT,
    value REAL,
    source TEXT,
    learn INTEGER NOT NULL,
    outcome TEXT,
    body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS checkpoints (seq INTEGER PRIMARY KEY, state TEXT NOT NULL);
"""

_INSERT = (
    "INSERT INTO events (v, type, time, robot, decision, arm, signal, value, source, learn,"
    " outcome, body) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)
_TYPES = frozenset({"config", "decision", "reward", "expiry", "arm"})


def _dumps(value: object) -> str:
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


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

    def __init__(self, path: Path, *, readonly: bool = False) -> None:
        self._path = Path(path)
        self._readonly = readonly
        self._lock = None if readonly else WriterLock(self._path)
        self._connection: sqlite3.Connection | None = None
        try:
            if readonly:
                # Not mode=ro: after a writer crashed, the first reader may have to
                # recover the WAL index, which needs write access to the -shm file.
                # query_only keeps this connection from changing the database.
                uri = "file:" + urllib.parse.quote(str(self._path.resolve())) + "?mode=rw"
                self._connection = sqlite3.connect(uri, uri=True, isolation_level=None)
                self._connection.execute("PRAGMA query_only=ON")
            else:
                self._connection = sqlite3.connect(self._path, isolation_level=None)
                tables = self._connection.execute(
                    "SELECT count(*) FROM sqlite_master WHERE type = 'table'"
                ).fetchone()[0]
                if tables:
                    self._check_meta()  # before changing anything in someone else's database
                self._connection.execute("PRAGMA journal_mode=WAL")
                self._connection.execute("PRAGMA synchronous=FULL")
                self._connection.executescript(
                    f"BEGIN IMMEDIATE; {_SCHEMA} INSERT OR IGNORE INTO meta VALUES "
                    f"('format', '{FORMAT}'), ('version', '{VERSION}'); COMMIT;"
                )
            self._check_meta()
        except sqlite3.DatabaseError as exc:
            self.close()
            raise CorruptStoreError(f"{self._path} is not a readable SQLite store: {exc}") from exc
        except BaseException:
            self.close()
            raise

    def _check_meta(self) -> None:
        try:
            meta = dict(self._db().execute("SELECT key, value FROM meta").fetchall())
        except sqlite3.OperationalError:
            meta = {}
        if meta.get("format") != FORMAT:
            raise CorruptStoreError(f"{self._path} is not a speechbandit ledger: {meta!r:.80}")
        if meta.get("version") != str(VERSION):
            raise CorruptStoreError(
                f"{self._path} has ledger format version {meta.get('version')!r}; "
                f"this speechbandit reads version {VERSION}"
            )

    def _db(self) -> sqlite3.Connection:
        if self._connection is None:
            raise LedgerClosedError(f"{self._path} is closed")
        return self._connection

    @property
    def path(self) -> Path:
        """The database file."""
        return self._path

    @property
    def readonly(self) -> bool:
        """Whether appending is refused."""
        return self._readonly

    def append(self, events: Sequence[Mapping[str, Any]]) -> list[int]:
        """Insert the events in one transaction; it commits durably (``synchronous=FULL``)."""
        if self._readonly:
            raise ReadOnlyError(f"{self._path} was opened read-only")
        db = self._db()
        seqs = []
        db.execute("BEGIN IMMEDIATE")
        try:
            for event in events:
                body = {key: value for key, value in event.items() if key != "checkpoint"}
                cursor = db.execute(
                    _INSERT,
                    (
                        VERSION,
                        event["type"],
                        event["time"],
                        event["robot"],
                        event.get("id"),
                        event.get("arm"),
                        event.get("signal"),
                        event.get("value"),
                        event.get("source"),
                        int(bool(event.get("learn", False))),
                        event.get("outcome"),
                        _dumps(body),
                    ),
                )
                seq = cursor.lastrowid
                assert seq is not None
                seqs.append(seq)
                checkpoint = event.get("checkpoint")
                if checkpoint is not None:
                    db.execute("INSERT INTO checkpoints VALUES (?, ?)", (seq, _dumps(checkpoint)))
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
        return seqs

    def scan(self) -> Iterator[Row]:
        """Every event in order, from the columns (config and arm events parsed whole)."""
        cursor = self._db().execute(
            "SELECT seq, v, type, time, robot, decision, arm, signal, value, source, learn,"
            " outcome, CASE WHEN type IN ('config', 'arm') THEN body END FROM events ORDER BY seq"
        )
        for (
            seq,
            v,
            kind,
            time,
            robot,
            decision,
            arm,
            signal,
            value,
            source,
            learn,
            outcome,
            body,
        ) in cursor:
            if v != VERSION or kind not in _TYPES:
                raise CorruptStoreError(
                    f"{self._path} event {seq}: type {kind!r}, format version {v!r}; "
                    f"this speechbandit reads version {VERSION}"
                )
            whole = None if body is None else self._parse(seq, body)
            yield (
                seq,
                kind,
                time,
                robot,
                decision,
                arm,
                signal,
                value,
                source,
                bool(learn),
                outcome,
                whole,
            )

    def _parse(self, seq: int, text: str) -> dict[str, Any]:
        where = f"{self._path} event {seq}"
        try:
            event = json.loads(text)
        except ValueError as exc:
            raise CorruptStoreError(f"{where}: not a JSON event ({exc})") from None
        return check_event(event, where)

    def checkpoint(self, upto: int | None = None) -> tuple[int, dict[str, Any]] | None:
        """The latest checkpoint (at or before event ``upto``, if given)."""
        row = (
            self._db()
            .execute(
                "SELECT seq, state FROM checkpoints WHERE seq <= ? ORDER BY seq DESC LIMIT 1",
                (2**62 if upto is None else upto,),
            )
            .fetchone()
        )
        if row is None:
            return None
        try:
            state = json.loads(row[1])
        except ValueError as exc:
            raise CorruptStoreError(f"{self._path} checkpoint {row[0]}: not JSON ({exc})") from None
        if not isinstance(state, dict):
            raise CorruptStoreError(f"{self._path} checkpoint {row[0]}: not a JSON object")
        return int(row[0]), state

    def event(self, seq: int) -> dict[str, Any]:
        """The whole event ``seq``."""
        row = self._db().execute("SELECT body FROM events WHERE seq = ?", (seq,)).fetchone()
        if row is None:
            raise CorruptStoreError(f"{self._path} has no event {seq}")
        return self._parse(seq, row[0])

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its row number, in order (with its checkpoint, if asked)."""
        if not checkpoints:
            for seq, body in self._db().execute("SELECT seq, body FROM events ORDER BY seq"):
                yield seq, self._parse(seq, body)
            return
        for seq, body, state in self._db().execute(
            "SELECT e.seq, e.body, c.state FROM events AS e"
            " LEFT JOIN checkpoints AS c ON c.seq = e.seq ORDER BY e.seq"
        ):
            event = self._parse(seq, body)
            if state is not None:
                try:
                    event["checkpoint"] = json.loads(state)
                except ValueError as exc:
                    raise CorruptStoreError(
                        f"{self._path} checkpoint {seq}: not JSON ({exc})"
                    ) from None
            yield seq, event

    def close(self) -> None:
        """Close the connection and release the lock (idempotent)."""
        if self._connection is not None:
            self._connection.close()
            self._connection = None
        if self._lock is not None:
            self._lock.release()
            self._lock = None
