"""Older stores (speechbandit 0.1, and ledger format 1 of 0.2): recognised, refused, upgraded.

Format 1 (speechbandit 0.2) is today's events without sequence numbers and
hash chain: JSON Lines records ending in ``,"crc":N}`` with ``"v":1``, and
SQLite schema 2. It is read, every checksum checked, and copied into a store
of today's format by :func:`upgrade_store` too.

The first release wrote the same events as today, without checksums: a JSON
Lines store whose lines end in ``}`` (no ``crc`` field), and an SQLite store
with no ``application_id``, ``meta`` saying ``version 1`` and tables
``events`` (with ``v`` and ``robot`` columns), ``bodies``, ``checkpoints``
and ``open_decisions``, and a policy checkpoint on every decision. Opening
one raises :class:`~speechbandit.ledger.errors.LegacyStoreError`, naming the
command that upgrades it; :func:`upgrade_store` reads it strictly and writes
a store of today's format beside it, leaving it untouched.
"""

from __future__ import annotations

import fcntl
import os
import shlex
import sqlite3
import urllib.parse
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

from ..errors import InvalidArgumentError
from ..policies import policy_from_dict
from .errors import CorruptStoreError, LegacyStoreError, TornRecordWarning
from .events import FORMAT, VERSION, check_event, decode_line, loads, row_crc
from .store import backend_of

__all__ = [
    "legacy_error",
    "release_of",
    "sniff_format1",
    "sniff_jsonl",
    "sniff_sqlite",
    "upgrade_store",
]

#: The ``meta`` rows and the tables of a first-release SQLite store.
_META: Final = {"format": FORMAT, "version": "1"}
_TABLES: Final = frozenset({"meta", "events", "bodies", "checkpoints", "open_decisions"})
_COLUMNS: Final = (
    "seq",
    "v",
    "type",
    "time",
    "robot",
    "decision",
    "arm",
    "signal",
    "value",
    "source",
    "learn",
    "outcome",
)
_HEADER: Final = b"SQLite format 3\x00"
_FIRST_LINE: Final = b'{"v":1,"type":"config",'


def legacy_error(path: Path, release: str = "0.1") -> LegacyStoreError:
    """The error that refuses the older store at ``path``, naming the upgrade.

    ``release`` is ``"0.1"`` (a first-release store) or ``"0.2"`` (ledger
    format 1, without sequence numbers and hash chain).
    """
    new = path.with_name(path.stem + (".v2" if release == "0.1" else ".v3") + path.suffix)
    command = f"speechbandit ledger upgrade {shlex.quote(str(path))} {shlex.quote(str(new))}"
    if release != "0.1":
        return LegacyStoreError(
            f"{path} is in ledger format 1 (speechbandit 0.2, without sequence numbers and "
            f"hash chain); upgrade it with: {command} (the old file is left as it is)"
        )
    return LegacyStoreError(
        f"{path} was written by speechbandit 0.1 (a first-release ledger, without "
        f"checksums); upgrade it with: {command} "
        "(the old file is left as it is)"
    )


def _connect(path: Path) -> sqlite3.Connection:
    """A read-only connection that writes nothing beside ``path`` when it has no WAL."""
    wal = path.with_name(path.name + "-wal")
    quoted = urllib.parse.quote(str(path))
    if wal.exists() and wal.stat().st_size > 0:
        uri = f"file:{quoted}?mode=ro"  # the WAL holds committed events: read through it
    else:
        uri = f"file:{quoted}?mode=ro&immutable=1"
    return sqlite3.connect(uri, uri=True, isolation_level=None)


def sniff_sqlite(path: Path) -> bool:
    """Whether ``path`` is a first-release SQLite ledger (read only, nothing written)."""
    try:
        with open(path, "rb") as file:
            header = file.read(100)
        if len(header) < 100 or not header.startswith(_HEADER) or header[68:72] != bytes(4):
            return False
        db = _connect(path)
        try:
            tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master")}
            if not _TABLES <= tables:
                return False
            meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
            columns = [row[1] for row in db.execute("PRAGMA table_info(events)")]
        finally:
            db.close()
    except (OSError, sqlite3.Error, UnicodeDecodeError, ValueError):
        return False
    return all(meta.get(key) == value for key, value in _META.items()) and columns == list(_COLUMNS)


def sniff_jsonl(first: bytes) -> bool:
    """Whether ``first`` (a whole first line) is a first-release config record."""
    if not first.startswith(_FIRST_LINE) or not first.endswith(b"}\n") or b',"crc":' in first:
        return False
    try:
        event = check_event(loads(first, "line 1"), "line 1", version=1)
    except CorruptStoreError:
        return False
    return event["type"] == "config" and isinstance(event.get("checkpoint"), dict)


def sniff_format1(first: bytes) -> bool:
    """Whether ``first`` (a whole first line) is a format-1 (speechbandit 0.2) config record."""
    try:
        event = decode_line(first, "line 1")
        event.pop("crc", None)
        event = check_event(event, "line 1", version=1)
    except CorruptStoreError:
        return False
    return event["type"] == "config" and isinstance(event.get("checkpoint"), dict)


def _format1_sqlite(path: Path) -> bool:
    """Whether ``path`` is an SQLite ledger of schema 2 (format 1)."""
    try:
        db = _connect(path)
    except sqlite3.Error:
        return False
    try:
        meta = dict(db.execute("SELECT key, value FROM meta").fetchall())
    except (sqlite3.Error, ValueError):
        return False
    finally:
        db.close()
    return meta == {"format": FORMAT, "schema": "2"}


def release_of(path: Path) -> str:
    """Which older format the store at ``path`` is in, as the upgrade names it."""
    try:
        if backend_of(path)[1] == "SQLiteStore":
            return "ledger format 1" if _format1_sqlite(path) else "speechbandit 0.1"
        with open(path, "rb") as file:
            first = file.readline()
    except (OSError, InvalidArgumentError):
        return "speechbandit 0.1"
    return "ledger format 1" if sniff_format1(first) else "speechbandit 0.1"


# -- reading -------------------------------------------------------------------


def _format1_jsonl_events(path: Path) -> Iterator[dict[str, Any]]:
    name = str(path)
    with open(path, "rb") as file:
        for number, line in enumerate(file, start=1):
            where = f"{name}:{number}"
            if not line.endswith(b"\n"):
                warnings.warn(
                    f"{where}: skipping a last line that was never completely written "
                    f"({len(line)} bytes, no newline); it was never acknowledged",
                    TornRecordWarning,
                    stacklevel=4,
                )
                return
            event = decode_line(line, where)
            event.pop("crc", None)
            yield check_event(event, where, version=1)


def _format1_sqlite_events(path: Path) -> Iterator[dict[str, Any]]:
    codes = {"decision": 0, "reward": 1, "expiry": 2, "config": 3, "arm": 4}
    db = _connect(path)
    try:
        rows = db.execute(
            "SELECT e.seq, e.type, e.time, e.decision, e.arm, e.signal, e.value, e.source,"
            " e.learn, e.outcome, e.checkpointed, e.crc, b.body, b.crc, c.state, c.crc"
            " FROM events e LEFT JOIN bodies b ON b.seq = e.seq"
            " LEFT JOIN checkpoints c ON c.seq = e.seq ORDER BY e.seq"
        )
        for row in rows:
            seq, kind, *values, carries, crc, body, body_crc, state, state_crc = row
            where = f"{path} event {seq}"
            if row_crc((codes.get(kind), *values, None, carries)) != crc:
                raise CorruptStoreError(f"{where}: the row's checksum does not match")
            if type(body) is not str or row_crc((body,)) != body_crc:
                raise CorruptStoreError(f"{where}: the event's body is missing or damaged")
            event = loads(body, where)
            if state is not None or carries:
                if type(state) is not str or row_crc((state,)) != state_crc:
                    raise CorruptStoreError(f"{where}: its checkpoint is missing or damaged")
                if type(event) is dict:
                    event["checkpoint"] = loads(state, where)
            yield check_event(event, where, version=1)
    except (sqlite3.Error, UnicodeDecodeError) as exc:
        raise CorruptStoreError(f"{path}: cannot read the format-1 store: {exc}") from None
    finally:
        db.close()


def _jsonl_events(path: Path) -> Iterator[dict[str, Any]]:
    name = str(path)
    with open(path, "rb") as file:
        for number, line in enumerate(file, start=1):
            where = f"{name}:{number}"
            if not line.endswith(b"\n"):
                warnings.warn(
                    f"{where}: skipping a last line that was never completely written "
                    f"({len(line)} bytes, no newline); it was never acknowledged",
                    TornRecordWarning,
                    stacklevel=4,
                )
                return
            if b',"crc":' in line:
                raise CorruptStoreError(f"{where}: a checksummed record in a first-release store")
            yield check_event(loads(line, where), where, version=1)


def _sqlite_events(path: Path) -> Iterator[dict[str, Any]]:
    db = _connect(path)
    try:
        rows = db.execute(
            "SELECT e.seq, e.v, e.type, e.time, e.robot, e.decision, e.arm, e.signal, e.value,"
            " e.source, e.learn, e.outcome, b.body, c.state FROM events e"
            " LEFT JOIN bodies b ON b.seq = e.seq LEFT JOIN checkpoints c ON c.seq = e.seq"
            " ORDER BY e.seq"
        )
        for row in rows:
            seq, version, kind, time, robot, did, arm, signal, value, source, learn, outcome = row[
                :12
            ]
            body, state = row[12], row[13]
            where = f"{path} events row {seq}"
            if type(body) is not str:
                raise CorruptStoreError(f"{where}: the event has no body")
            event = loads(body, where)
            if type(event) is dict and state is not None:
                if type(state) is not str:
                    raise CorruptStoreError(f"{where}: a malformed checkpoint")
                event["checkpoint"] = loads(state, where)
            check_event(event, where, version=1)
            expected = (
                event["v"],
                event["type"],
                float(event["time"]),
                event["robot"],
                event.get("id"),
                event.get("arm"),
                event["learn_from"] if event["type"] == "decision" else event.get("signal"),
                None if event.get("value") is None else float(event["value"]),
                event.get("source"),
                int(bool(event.get("learn", False))),
                event.get("outcome"),
            )
            stored = (version, kind, time, robot, did, arm, signal, value, source, learn, outcome)
            if stored != expected:
                raise CorruptStoreError(f"{where}: the row and its body disagree")
            yield event
    except (sqlite3.Error, UnicodeDecodeError) as exc:
        raise CorruptStoreError(f"{path}: cannot read the first-release store: {exc}") from None
    finally:
        db.close()


def _converted(events: Iterator[dict[str, Any]], path: Path) -> list[dict[str, Any]]:
    """Today's events: checkpoints and policy names in today's form (same state)."""
    from .learner import _json_ready

    out: list[dict[str, Any]] = []
    name: str | None = None
    config: Any = None
    for event in events:
        checkpoint = event.pop("checkpoint", None)
        if checkpoint is not None:
            try:
                policy = policy_from_dict(checkpoint)
                checkpoint = policy.to_dict()
            except Exception as exc:  # any damage to the stored form, however it shows
                raise CorruptStoreError(
                    f"{path}: a bad checkpoint in event {len(out) + 1}: {exc}"
                ) from exc
            name, config = policy.name, _json_ready(policy.config(), "the policy configuration")
            event["checkpoint"] = checkpoint
        if event["type"] in ("config", "decision"):
            if name is None:
                raise CorruptStoreError(f"{path}: the log does not start with a policy checkpoint")
            event["policy"], event["policy_config"] = name, config
        out.append(event)
    if not out or out[0]["type"] != "config":
        raise CorruptStoreError(f"{path}: the log does not start with a config event")
    return out


def read_legacy(path: Path) -> list[dict[str, Any]]:
    """Every event of the older store at ``path``, checked, in today's form (and version)."""
    events: list[dict[str, Any]]
    if backend_of(path)[1] == "SQLiteStore":
        if sniff_sqlite(path):
            events = _converted(_sqlite_events(path), path)
        elif _format1_sqlite(path):
            events = list(_format1_sqlite_events(path))
        else:
            raise CorruptStoreError(f"{path} is not a first-release (0.1) or format-1 ledger")
    else:
        with open(path, "rb") as file:
            first = file.readline()
        if sniff_jsonl(first):
            events = _converted(_jsonl_events(path), path)
        elif sniff_format1(first):
            events = list(_format1_jsonl_events(path))
        else:
            raise CorruptStoreError(f"{path} is not a first-release (0.1) or format-1 ledger")
    for event in events:
        event["v"] = VERSION
    return events


# -- upgrading -----------------------------------------------------------------


def _check_path(value: object, what: str) -> Path:
    if not isinstance(value, (str, os.PathLike)) or isinstance(value, bytes):
        raise InvalidArgumentError(f"{what} must be a str or a path, got {value!r:.80}")
    path = Path(value)
    backend_of(path)
    return path


def upgrade_store(old: str | os.PathLike[str], new: str | os.PathLike[str]) -> int:
    """Copy the older store ``old`` (0.1, or format 1) into a new store of today's format.

    Every event is read and checked as today's reader checks it (a torn last
    JSONL line, never acknowledged, is skipped with a ``TornRecordWarning``);
    the new store holds the same events with checksums, and
    ``Learner.open(new)`` resumes exactly where the old learner was: the same
    posteriors, pending decisions and random generator. ``new`` may use any
    suffix of ``STORE_SUFFIXES`` (JSON Lines to SQLite works too). ``old`` is
    not written to (stop the robot first: a running first-release writer is
    refused). ``new`` must not exist; if the upgrade fails, there is no
    ``new``.

    Returns the number of events copied.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import speechbandit
    >>> from speechbandit import Learner
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> repo = pathlib.Path(speechbandit.__file__).parents[2]
    >>> old = repo / "tests/data/ledger_v1/thompson.jsonl"  # written by speechbandit 0.1
    >>> upgrade_store(old, folder / "thompson.db")
    52
    >>> with Learner.open(folder / "thompson.db", readonly=True) as learner:
    ...     len(learner), len(learner.pending_ids())
    (20, 4)
    """
    source = _check_path(old, "the store to upgrade")
    target = _check_path(new, "the new store")
    if not source.is_file():
        raise InvalidArgumentError(f"there is no store at {str(source)!r} to upgrade")
    if os.path.realpath(source) == os.path.realpath(target):
        raise InvalidArgumentError("the new store must be another file than the old one")
    if os.path.lexists(target):
        raise InvalidArgumentError(f"{str(target)!r} exists; the upgrade writes a new file")
    if not target.parent.is_dir():
        raise InvalidArgumentError(f"{str(target)!r}: the folder {str(target.parent)!r} is missing")
    lock = _old_writer_lock(source)
    try:
        events = read_legacy(source)
        return _write(events, target)
    finally:
        if lock is not None:
            os.close(lock)


def _old_writer_lock(source: Path) -> int | None:
    """A shared lock on the first release's ``<store>.lock`` (if there is one), or refusal."""
    lockfile = source.with_name(source.name + ".lock")
    try:
        fd = os.open(lockfile, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise LegacyStoreError(
            f"{source} is open for writing by a first-release learner; stop it, then upgrade"
        ) from None
    return fd


def _write(events: list[dict[str, Any]], target: Path) -> int:
    """Write ``events`` to a hidden file beside ``target``, check it opens, then link it."""
    from .learner import Learner
    from .store import open_store

    scratch = target.with_name(f".{target.stem}.upgrading-{os.getpid()}{target.suffix}")
    leftovers = [scratch.with_name(scratch.name + end) for end in ("", "-wal", "-shm")]
    try:
        store = open_store(scratch)
        try:
            store.append(events)
        finally:
            store.close()
        with Learner.open(scratch, readonly=True) as learner:
            learner.posteriors()  # rebuilt: the log replays as today's reader reads it
        os.link(scratch, target)  # fails if ``target`` appeared meanwhile: nothing replaced
        folder = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(folder)
        finally:
            os.close(folder)
    except FileExistsError:
        raise InvalidArgumentError(
            f"{str(target)!r} exists; the upgrade writes a new file"
        ) from None
    finally:
        for leftover in leftovers:
            try:
                os.unlink(leftover)
            except FileNotFoundError:
                pass
    return len(events)
