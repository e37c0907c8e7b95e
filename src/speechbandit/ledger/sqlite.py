"""The SQLite store (the default, ``*.db``): WAL, ``synchronous=FULL``, one transaction per call.

Each event is a row of ``events`` holding the columns replay needs, its
whole JSON in ``bodies`` and, if it has one, its policy checkpoint in
``checkpoints``: inserts in one transaction. ``open_decisions`` is an index
derived from the log in the same transaction (a decision is inserted, and
deleted by the reward of its condition, by a reward the policy learnt from,
or by its expiry), so finding the
pending decisions of a long log does not mean grouping all of it. Rebuilding
a learner scans only the compact ``events`` table and parses no JSON but the
latest checkpoint's (and the few config and arm events).
"""

from __future__ import annotations

import json
import sqlite3
import urllib.parse
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import CorruptStoreError, LedgerClosedError, ReadOnlyError
from .events import FORMAT, KINDS, VERSION, check_event
from .snapshot import Snapshot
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
    outcome TEXT
);
CREATE TABLE IF NOT EXISTS bodies (seq INTEGER PRIMARY KEY, body TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS checkpoints (seq INTEGER PRIMARY KEY, state TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS open_decisions (
    decision TEXT PRIMARY KEY,
    seq INTEGER NOT NULL,
    arm TEXT NOT NULL,
    time REAL NOT NULL,
    condition TEXT NOT NULL
) WITHOUT ROWID;
"""

_INSERT = (
    "INSERT INTO events (v, type, time, robot, decision, arm, signal, value, source, learn,"
    " outcome) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
)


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
                self._connection = sqlite3.connect(
                    uri, uri=True, isolation_level=None, check_same_thread=False
                )
                self._connection.execute("PRAGMA query_only=ON")
            else:
                self._connection = sqlite3.connect(
                    self._path, isolation_level=None, check_same_thread=False
                )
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
                        event["learn_from"] if event["type"] == "decision" else event.get("signal"),
                        event.get("value"),
                        event.get("source"),
                        int(bool(event.get("learn", False))),
                        event.get("outcome"),
                    ),
                )
                seq = cursor.lastrowid
                assert seq is not None
                seqs.append(seq)
                db.execute("INSERT INTO bodies VALUES (?, ?)", (seq, _dumps(body)))
                kind = event["type"]
                if kind == "decision":
                    db.execute(
                        "INSERT INTO open_decisions VALUES (?, ?, ?, ?, ?)",
                        (event["id"], seq, event["arm"], event["time"], event["learn_from"]),
                    )
                elif kind == "reward":
                    db.execute(
                        "DELETE FROM open_decisions WHERE decision = ? AND (condition = ? OR ?)",
                        (event["id"], event["signal"], int(bool(event["learn"]))),
                    )
                elif kind == "expiry":
                    db.execute("DELETE FROM open_decisions WHERE decision = ?", (event["id"],))
                checkpoint = event.get("checkpoint")
                if checkpoint is not None:
                    db.execute("INSERT INTO checkpoints VALUES (?, ?)", (seq, _dumps(checkpoint)))
            db.execute("COMMIT")
        except BaseException:
            db.execute("ROLLBACK")
            raise
        return seqs

    def snapshot(self) -> Snapshot:
        """The ledger's state, from a few queries in one read transaction.

        SQLite does the grouping (which decisions are pending, which expired)
        in C, so a million events take a fraction of what a row-by-row
        replay would.
        """
        db = self._db()
        db.execute("BEGIN")
        try:
            return self._snapshot(db)
        finally:
            db.execute("COMMIT")

    def _snapshot(self, db: sqlite3.Connection) -> Snapshot:
        types = ", ".join(f"'{kind}'" for kind in sorted(KINDS))
        # One pass for the first malformed row and the last event that must
        # carry a checkpoint.
        bad, carrier = db.execute(
            f"SELECT min(CASE WHEN v != ? OR type NOT IN ({types}) THEN seq END),"
            " max(CASE WHEN type IN ('decision', 'arm') THEN seq END) FROM events",
            (VERSION,),
        ).fetchone()
        if bad is not None:
            kind, version = db.execute(
                "SELECT type, v FROM events WHERE seq = ?", (bad,)
            ).fetchone()
            raise CorruptStoreError(
                f"{self._path} event {bad}: type {kind!r}, format version {version!r}; "
                f"this speechbandit reads version {VERSION}"
            )
        snapshot = Snapshot()
        first = db.execute("SELECT seq, type FROM events ORDER BY seq LIMIT 1").fetchone()
        if first is None:
            return snapshot
        if first[1] != "config":
            raise CorruptStoreError(f"{self._path}: the log does not start with a config event")
        config = db.execute(
            "SELECT b.seq, b.body FROM events AS e JOIN bodies AS b ON b.seq = e.seq"
            " WHERE e.type = 'config' ORDER BY e.seq DESC LIMIT 1"
        ).fetchone()
        snapshot.config = self._parse(config[0], config[1])
        checkpoint = self._checkpoint(db)
        if checkpoint is None or (carrier is not None and checkpoint[0] < carrier):
            raise CorruptStoreError(
                f"{self._path}: the policy checkpoint of event {carrier or first[0]} is missing"
            )
        snapshot.checkpoint = checkpoint
        snapshot.tail = [
            (arm, value, time)
            for arm, value, time in db.execute(
                "SELECT arm, CASE WHEN type = 'expiry' THEN 0.0 ELSE value END, time FROM events"
                " WHERE seq > ? AND learn = 1 AND type IN ('reward', 'expiry') ORDER BY seq",
                (checkpoint[0],),
            )
        ]
        decisions = snapshot.decisions = dict(
            db.execute("SELECT decision, seq FROM events WHERE type = 'decision' ORDER BY seq")
        )
        snapshot.pending = {
            did: (arm, time, condition)
            for did, arm, time, condition in db.execute(
                "SELECT decision, arm, time, condition FROM open_decisions ORDER BY seq"
            )
        }
        for seq, did, outcome in db.execute(
            "SELECT seq, decision, outcome FROM events WHERE type = 'expiry' ORDER BY seq"
        ):
            if did not in decisions:
                raise CorruptStoreError(f"{self._path} event {seq}: expiry of unknown {did!r}")
            snapshot.expired[did] = outcome
        rewards, signals = snapshot.rewards, snapshot.signals
        for seq, did, signal, value, source, time in db.execute(
            "SELECT seq, decision, signal, value, source, time FROM events WHERE type = 'reward'"
            " ORDER BY seq"
        ):
            entry = rewards.get(did)
            if entry is None:
                if did not in decisions:
                    raise CorruptStoreError(f"{self._path} event {seq}: reward for unknown {did!r}")
                rewards[did] = {signal: (value, source, time)}
            else:
                entry[signal] = (value, source, time)
            if signal not in signals:
                signals.add(signal)
        return snapshot

    def _parse(self, seq: int, text: str) -> dict[str, Any]:
        where = f"{self._path} event {seq}"
        try:
            event = json.loads(text)
        except ValueError as exc:
            raise CorruptStoreError(f"{where}: not a JSON event ({exc})") from None
        return check_event(event, where)

    def checkpoint(self) -> tuple[int, dict[str, Any]] | None:
        """The latest checkpoint and its event's row number."""
        return self._checkpoint(self._db())

    def _checkpoint(self, db: sqlite3.Connection) -> tuple[int, dict[str, Any]] | None:
        row = db.execute("SELECT seq, state FROM checkpoints ORDER BY seq DESC LIMIT 1").fetchone()
        if row is None:
            return None
        try:
            state = json.loads(row[1])
        except ValueError as exc:
            raise CorruptStoreError(f"{self._path} checkpoint {row[0]}: not JSON ({exc})") from None
        if not isinstance(state, dict):
            raise CorruptStoreError(f"{self._path} checkpoint {row[0]}: not a JSON object")
        return int(row[0]), state

    def where(self, seq: int) -> str:
        """``file event N``: the event's sequence number in the log table."""
        return f"{self._path} event {seq}"

    def event(self, seq: int) -> dict[str, Any]:
        """The whole event ``seq``."""
        row = self._db().execute("SELECT body FROM bodies WHERE seq = ?", (seq,)).fetchone()
        if row is None:
            raise CorruptStoreError(f"{self._path} has no event {seq}")
        return self._parse(seq, row[0])

    def events(self, *, checkpoints: bool = False) -> Iterator[tuple[int, dict[str, Any]]]:
        """Every whole event with its row number, in order (with its checkpoint, if asked)."""
        if not checkpoints:
            for seq, body in self._db().execute("SELECT seq, body FROM bodies ORDER BY seq"):
                yield seq, self._parse(seq, body)
            return
        for seq, body, state in self._db().execute(
            "SELECT b.seq, b.body, c.state FROM bodies AS b"
            " LEFT JOIN checkpoints AS c ON c.seq = b.seq ORDER BY b.seq"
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
        """Close the connection and release the lock (idempotent), the lock in any case."""
        try:
            if self._connection is not None:
                connection, self._connection = self._connection, None
                connection.close()
        finally:
            if self._lock is not None:
                lock, self._lock = self._lock, None
                lock.release()
