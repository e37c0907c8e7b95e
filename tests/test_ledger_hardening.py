"""Hardening: one writer per file whatever its name, refused calls change nothing, bad bytes fail.

Each test names the item of the hardening issue it covers. "Unchanged" means
every file in the store's folder, byte for byte (``_files``).
"""

from __future__ import annotations

import math
import os
import sqlite3
import subprocess
import sys
from fractions import Fraction
from pathlib import Path
from typing import Any

import pytest

from speechbandit import (
    SPEECH_ARMS,
    InvalidArgumentError,
    InvalidRewardError,
    Learner,
    ThompsonSampling,
)
from speechbandit.errors import (
    ClosedError,
    CorruptStoreError,
    InvalidStateError,
    LedgerError,
    StoreLockedError,
    StoreWriteError,
    UnknownNameError,
)
from speechbandit.ledger import STORE_SUFFIXES, replay
from speechbandit.ledger.events import GENESIS, decode_line, encode_line


class Clock:
    """A settable clock, in seconds since the epoch."""

    def __init__(self, now: float = 1_700_000_000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


@pytest.fixture(params=[".db", ".jsonl"])
def suffix(request: pytest.FixtureRequest) -> str:
    """Each backend."""
    return str(request.param)


def thompson(seed: int = 1) -> ThompsonSampling:
    """The field study's policy."""
    return ThompsonSampling(SPEECH_ARMS, seed=seed)


def _files(folder: Path) -> dict[str, bytes]:
    """Every file in ``folder`` and its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _store(path: Path, decisions: int = 3, **options: Any) -> list[str]:
    """A store with ``decisions`` decisions, every other one rewarded; their ids."""
    ids = []
    with Learner.open(path, thompson(), **options) as learner:
        for number in range(decisions):
            decision = learner.decide({"n": number})
            ids.append(decision.id)
            if number % 2 == 0:
                learner.reward(decision.id, 1.0)
    return ids


def test_store_suffixes_are_one_tuple() -> None:
    """STORE_SUFFIXES lists every ending a learner opens (item: one STORE_SUFFIXES)."""
    assert STORE_SUFFIXES == (".db", ".sqlite", ".sqlite3", ".jsonl")


def test_error_classes_are_in_the_tree() -> None:
    """CorruptStoreError is a LedgerError (not bad input); ClosedError is a ClosedError."""
    assert issubclass(CorruptStoreError, LedgerError)
    assert not issubclass(CorruptStoreError, ValueError)
    assert issubclass(ClosedError, ClosedError)
    assert issubclass(StoreWriteError, LedgerError)


# -- 1. one writer per file, whatever its name -------------------------------------


@pytest.mark.parametrize("link", ["symlink", "hardlink", "relative"])
def test_a_second_writer_through_another_name_is_refused(
    tmp_path: Path, suffix: str, link: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A symlink, a hard link or a relative path to an open store meets its lock."""
    path = tmp_path / f"store{suffix}"
    other = tmp_path / "other" / f"alias{suffix}"
    other.parent.mkdir()
    with Learner.open(path, thompson()) as writer:
        writer.decide()
        if link == "symlink":
            other.symlink_to(path)
        elif link == "hardlink":
            os.link(path, other)
        else:
            monkeypatch.chdir(tmp_path / "other")
            other = Path("..") / path.name
        before = _files(tmp_path)
        with pytest.raises(StoreLockedError, match=rf"process {os.getpid()}, this process"):
            Learner.open(other)
        assert _files(tmp_path) == before
        assert len(writer) == 1


def test_a_writer_in_another_process_is_told_the_holder(tmp_path: Path, suffix: str) -> None:
    """Another process opening by a symlink is refused and told our pid and command."""
    path = tmp_path / f"store{suffix}"
    alias = tmp_path / f"alias{suffix}"
    script = (
        "import sys\nfrom speechbandit import Learner\n"
        "from speechbandit.ledger import StoreLockedError\n"
        "try:\n    Learner.open(sys.argv[1])\nexcept StoreLockedError as e:\n"
        "    print('locked', e)\n"
    )
    with Learner.open(path, thompson()) as writer:
        writer.decide()
        alias.symlink_to(path)
        other = subprocess.run(
            [sys.executable, "-c", script, str(alias)], capture_output=True, text=True, check=True
        )
    assert other.stdout.startswith("locked"), other.stderr
    assert f"process {os.getpid()} (" in other.stdout and "unknown" not in other.stdout


def test_two_processes_through_a_symlink_lose_nothing(tmp_path: Path, suffix: str) -> None:
    """The issue's case: one writer by the name, one by a symlink; only one gets in."""
    path = tmp_path / f"store{suffix}"
    alias = tmp_path / f"alias{suffix}"
    _store(path, 1)
    alias.symlink_to(path)
    script = (
        "import sys\nfrom speechbandit import Learner\n"
        "from speechbandit.ledger import StoreLockedError\n"
        "try:\n    learner = Learner.open(sys.argv[1])\nexcept StoreLockedError:\n"
        "    print('locked'); raise SystemExit\n"
        "for _ in range(20):\n    learner.reward(learner.decide().id, 1.0)\n"
        "print('wrote'); sys.stdin.read(); learner.close()\n"
    )
    first = subprocess.Popen(
        [sys.executable, "-c", script, str(path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert first.stdout is not None and first.stdout.readline().strip() == "wrote"
    second = subprocess.run(
        [sys.executable, "-c", script, str(alias)], capture_output=True, text=True, check=True
    )
    first.communicate("")
    assert second.stdout.strip() == "locked"
    with Learner.open(path, readonly=True) as learner:
        assert learner.posteriors() == {
            name: beta
            for name, beta in replay(path).posteriors().items()  # type: ignore[attr-defined]
        }
        assert sum(b.alpha - 1 for b in learner.posteriors().values()) == 21


# -- 2. recognise a store before writing a byte ---------------------------------------


@pytest.mark.parametrize(
    "content",
    [b"not a ledger at all\nsecond\n", b'{"a": 1}\n{"b": 2}', b"\x00\x01binary"],
    ids=["text", "json", "binary"],
)
def test_a_jsonl_file_that_is_not_a_ledger_is_left_alone(tmp_path: Path, content: bytes) -> None:
    """Item 2: a foreign *.jsonl is refused before a byte changes (it lost its last line)."""
    path = tmp_path / "notes.jsonl"
    path.write_bytes(content)
    for policy in (None, thompson()):
        with pytest.raises(CorruptStoreError, match="not a speechbandit ledger"):
            Learner.open(path, policy)
        with pytest.raises(CorruptStoreError):
            Learner.open(path, readonly=True)
    assert _files(tmp_path) == {"notes.jsonl": content}


def test_an_sqlite_file_of_another_program_is_left_alone(tmp_path: Path) -> None:
    """Item 2: another program's database gets no schema and no -wal/-shm files."""
    path = tmp_path / "other.db"
    connection = sqlite3.connect(path)
    connection.executescript("CREATE TABLE notes (text TEXT); INSERT INTO notes VALUES ('hi');")
    connection.close()
    before = _files(tmp_path)
    for policy in (None, thompson()):
        with pytest.raises(CorruptStoreError, match="not a speechbandit ledger"):
            Learner.open(path, policy)
    with pytest.raises(CorruptStoreError):
        Learner.open(path, readonly=True)
    assert _files(tmp_path) == before


def test_an_empty_file_without_a_policy_stays_empty(tmp_path: Path, suffix: str) -> None:
    """Item 2: an empty store file opened without a policy is refused and stays empty."""
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    with pytest.raises(InvalidArgumentError, match="holds no ledger yet"):
        Learner.open(path)
    with pytest.raises(InvalidArgumentError, match="holds no ledger yet"):
        Learner.open(path, readonly=True)
    assert _files(tmp_path) == {path.name: b""}
    with Learner.open(path, thompson()) as learner:  # with a policy it becomes the store
        learner.decide()
    with Learner.open(path) as learner:
        assert len(learner) == 1


def test_a_refused_reward_writes_no_expiry(tmp_path: Path, suffix: str) -> None:
    """Item 2: a reward refused after the timeout passed leaves the files as they were."""
    path = tmp_path / f"store{suffix}"
    clock = Clock()
    with Learner.open(path, thompson(), reward_timeout=60.0, clock=clock) as learner:
        old = learner.decide()
        clock.now += 120.0  # old is due to expire, but no call has run the sweep yet
        before = _files(tmp_path)
        state = learner.policy.to_dict()
        for call in (
            lambda: learner.reward("01ARZ3NDEKTSV4RRFFQ69G5FAV", 1.0),
            lambda: learner.reward(old.id, 1.5),
            lambda: learner.reward(old.id, 1.0, signal="arm"),
            lambda: learner.reward(old.id, 1.0),  # expired now
            lambda: learner.decide({"deep": [[[]]] * 2, "nan": math.nan}),
            lambda: learner.decide(allowed=["XX"]),
        ):
            with pytest.raises(InvalidArgumentError):
                call()
            assert _files(tmp_path) == before
        assert learner.policy.to_dict() == state and learner.pending_ids() == []
        assert learner.expired_ids() == [old.id]
    with pytest.raises(InvalidStateError):
        with Learner.open(path, clock=clock) as again:
            again.reward(old.id, 1.0)


def test_a_failing_clock_leaves_no_store_and_no_lock(tmp_path: Path, suffix: str) -> None:
    """Item 12: a clock returning NaN (or raising, or far future) creates nothing."""
    for clock in (lambda: math.nan, lambda: 1e300, lambda: 1 / 0, lambda: "now"):
        with pytest.raises(InvalidArgumentError, match="clock"):
            Learner.open(tmp_path / f"new{suffix}", thompson(), clock=clock)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


def test_a_folder_is_not_a_store(tmp_path: Path, suffix: str) -> None:
    """Item 9: a store path that is a folder is a clear error, and leaves nothing behind."""
    folder = tmp_path / f"folder{suffix}"
    folder.mkdir()
    for readonly in (False, True):
        with pytest.raises(InvalidArgumentError, match="is a folder"):
            Learner.open(folder, thompson(), readonly=readonly)
    with pytest.raises(InvalidArgumentError, match="does not exist"):
        Learner.open(tmp_path / "missing" / f"x{suffix}", thompson())
    assert [p.name for p in tmp_path.iterdir()] == [folder.name]
    assert list(folder.iterdir()) == []


# -- 3. events read from disk are checked as the API checks them ----------------------


def _lines(path: Path) -> list[bytes]:
    return path.read_bytes().splitlines(keepends=True)


def _rechain(events: list[dict[str, Any]]) -> list[bytes]:
    """Lines for decoded events (their store fields dropped), numbered and chained afresh."""
    lines, link = [], GENESIS
    for seq, event in enumerate(events, start=1):
        fields = {k: v for k, v in event.items() if k not in ("seq", "chain", "crc")}
        line, link = encode_line(fields, seq, link)
        lines.append(line)
    return lines


def _tamper(lines: list[bytes], index: int, **changes: Any) -> list[bytes]:
    """``lines`` with one event changed, the whole file renumbered and rechained (valid CRCs)."""
    events = [decode_line(line, "test") for line in lines]
    events[index].update(changes)
    return _rechain(events)


def test_a_log_merged_with_a_copy_of_itself_is_refused(tmp_path: Path) -> None:
    """Item 9: repeated records (a log merged with a copy of itself) name the first repeat."""
    path = tmp_path / "merged.jsonl"
    _store(path, 4)
    lines = _lines(path)
    rewards = [line for line in lines if b'"type":"reward"' in line]
    path.write_bytes(b"".join(lines + rewards))
    before = path.read_bytes()
    line = len(lines) + 1
    for open_it in (lambda: Learner.open(path), lambda: Learner.open(path, readonly=True)):
        with pytest.raises(CorruptStoreError, match=rf"merged.jsonl:{line}: record 3 again"):
            open_it()
    with pytest.raises(CorruptStoreError, match="again"):
        replay(path)
    assert path.read_bytes() == before
    # Renumbered and rechained (a deliberate merge), the repeats are read once.
    renumbered = path.with_name("renumbered.jsonl")
    renumbered.write_bytes(b"".join(_rechain([decode_line(x, "t") for x in lines + rewards])))
    original = path.with_name("original.jsonl")
    original.write_bytes(b"".join(lines))
    with Learner.open(original, readonly=True) as learner:
        live = learner.posteriors()
    with Learner.open(renumbered) as learner:
        assert learner.posteriors() == live
        assert learner.reward(learner.decision_ids()[0], 1.0) is False
    assert replay(renumbered).posteriors() == live  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"arm": "FD"}, "names arm"),
        ({"value": 5.0}, "would refuse"),
        ({"value": 0.5, "signal": "R_c"}, "marked as learnt"),
        ({"learn": "yes"}, "malformed 'learn'"),
    ],
)
def test_a_tampered_reward_line_is_refused(
    tmp_path: Path, change: dict[str, Any], problem: str
) -> None:
    """Item 3: a reward naming another arm, a learnt 5.0, a mislabelled signal: refused."""
    path = tmp_path / "tampered.jsonl"
    _store(path, 4)
    lines = _lines(path)
    first = next(i for i, line in enumerate(lines) if b'"type":"reward"' in line)
    event = decode_line(lines[first], "test")
    if change.get("arm") == event["arm"]:
        change = {"arm": "SC"}
    lines = _tamper(lines, first, **change)
    path.write_bytes(b"".join(lines))
    before = path.read_bytes()
    for open_it in (lambda: Learner.open(path), lambda: Learner.open(path, readonly=True)):
        with pytest.raises(CorruptStoreError, match=problem):
            open_it()
    with pytest.raises(CorruptStoreError, match=problem):
        replay(path)
    assert path.read_bytes() == before


def test_nan_in_a_line_is_refused(tmp_path: Path) -> None:
    """Item 3: NaN written into a line (with a valid checksum) is not a number."""
    path = tmp_path / "nan.jsonl"
    _store(path, 2)
    lines = _lines(path)
    index = next(i for i, line in enumerate(lines) if b'"type":"reward"' in line)
    text = lines[index].replace(b'"value":1.0', b'"value":NaN')
    body = text[: text.rfind(b',"crc":')]
    import zlib

    lines[index] = body + b',"crc":%d}\n' % zlib.crc32(body)
    path.write_bytes(b"".join(lines))
    with pytest.raises(CorruptStoreError, match="NaN"):
        Learner.open(path, readonly=True)


def test_a_changed_byte_is_caught_by_the_checksum(tmp_path: Path, suffix: str) -> None:
    """A reward changed on disk from 1.0 to 0.0 is a CorruptStoreError, not a new value."""
    path = tmp_path / f"flip{suffix}"
    _store(path, 2)
    if suffix == ".jsonl":
        path.write_bytes(path.read_bytes().replace(b'"value":1.0', b'"value":0.0', 1))
    else:
        connection = sqlite3.connect(path)
        connection.execute("UPDATE events SET value = 0.0 WHERE type = 'reward'")
        connection.commit()
        connection.close()
    with pytest.raises(CorruptStoreError, match="checksum"):
        Learner.open(path, readonly=True)


def test_a_deep_jsonl_line_and_a_deep_context_are_refused(tmp_path: Path) -> None:
    """Item 9: a 5,000-deep context is bad input; a 5,000-deep line is a damaged store."""
    path = tmp_path / "deep.jsonl"
    deep: Any = 1
    for _ in range(5000):
        deep = {"a": deep}
    nested_lists: Any = [1]
    for _ in range(40):
        nested_lists = [nested_lists]
    with Learner.open(path, thompson()) as learner:
        before = path.read_bytes()
        with pytest.raises(InvalidArgumentError, match="nested deeper"):
            learner.decide({"deep": deep})
        with pytest.raises(InvalidArgumentError, match="nested deeper"):
            learner.decide({"deep": nested_lists})
        assert path.read_bytes() == before
    body = b'{"v":1,"type":"reward","deep":' + b"[" * 5000 + b"]" * 5000
    import zlib

    path.write_bytes(before + body + b',"crc":%d}\n' % zlib.crc32(body))
    with pytest.raises(CorruptStoreError, match="nested too deeply"):
        Learner.open(path, readonly=True)


# -- 4. damaged SQLite, 5. disk full --------------------------------------------------


def test_damaged_sqlite_pages_are_corrupt_store_errors(tmp_path: Path) -> None:
    """Item 4: overwritten pages give CorruptStoreError naming the store, never sqlite3 errors."""
    path = tmp_path / "store.db"
    _store(path, 30)
    whole = path.read_bytes()
    page = 4096
    for number in range(1, len(whole) // page):
        damaged = bytearray(whole)
        damaged[number * page : number * page + 200] = bytes(range(200))
        path.write_bytes(bytes(damaged))
        try:
            with Learner.open(path, readonly=True) as learner:
                for did in learner.decision_ids():
                    learner.decision(did)
                learner.export_csv(tmp_path / "out.csv")
            replay(path)
        except CorruptStoreError as exc:
            assert str(path) in str(exc)
        assert path.read_bytes() == bytes(damaged)


def _mount_tiny_filesystem(folder: Path) -> None:
    folder.mkdir()
    if os.geteuid() != 0:
        pytest.skip("needs root to mount a 64 KiB tmpfs (a real full disk)")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(folder)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip()})")


def test_a_full_disk_is_a_ledger_error_and_nothing_is_half_written(
    tmp_path: Path, suffix: str
) -> None:
    """Item 5: on a real full disk the call says so, keeps nothing, and the store reopens."""
    disk = tmp_path / "disk"
    _mount_tiny_filesystem(disk)
    try:
        path = disk / f"store{suffix}"
        learner = Learner.open(path, thompson())
        decided: list[str] = []
        rewarded_ids: list[str] = []  # (not an id + "R" marker: an id may itself end in R)
        with pytest.raises(StoreWriteError, match="disk is full") as raised:
            for _ in range(10_000):
                decision = learner.decide({"padding": "x" * 200})
                decided.append(decision.id)
                learner.reward(decision.id, 1.0)
                rewarded_ids.append(decision.id)
        assert "nothing was kept" in str(raised.value)
        assert learner.closed
        with pytest.raises(ClosedError):
            learner.decide()
        with Learner.open(path, readonly=True) as again:
            stored = again.decision_ids()
            rewarded = [d for d in stored if again.decision(d).rewards]
        assert stored == decided
        assert rewarded == rewarded_ids
        assert replay(path).posteriors() == again.posteriors()  # type: ignore[attr-defined]
    finally:
        subprocess.run(["umount", str(disk)], check=False)


# -- 9, 12, issue 19: values that are not what they seem ------------------------------


@pytest.mark.parametrize(
    "options",
    [
        {"reward_timeout": 10**400},
        {"reward_timeout": Fraction(10**400)},
        {"reward_timeout": -(10**400)},
        {"robot_id": 5},
        {"timeout_outcome": ["failure"]},
        {"readonly": 1},
        {"replace_policy": "yes"},
    ],
)
def test_open_refuses_overflowing_and_mistyped_options(
    tmp_path: Path, suffix: str, options: dict[str, Any]
) -> None:
    """Item 9: 10**400 and friends are InvalidArgumentError, and no store appears."""
    with pytest.raises(InvalidArgumentError):
        Learner.open(tmp_path / f"s{suffix}", thompson(), **options)
    assert list(tmp_path.iterdir()) == []


def test_rewards_that_are_not_numbers_or_are_ratings(tmp_path: Path, suffix: str) -> None:
    """Item 12 and issue 19: True is not a rating; a 6 given as a reward names UserRating."""
    with Learner.open(tmp_path / f"s{suffix}", thompson()) as learner:
        decision = learner.decide()
        for value in (True, False, 10**400, Fraction(10**400), "6"):
            with pytest.raises(InvalidRewardError):
                learner.reward(decision.id, value, signal="rating")  # type: ignore[arg-type]
        with pytest.raises(InvalidRewardError, match="UserRating") as raised:
            learner.reward(decision.id, 6)
        assert 'signal="rating"' in str(raised.value)
        with pytest.raises(InvalidRewardError) as plain:
            learner.reward(decision.id, -1)
        assert "UserRating" not in str(plain.value)
        with pytest.raises(InvalidRewardError):
            learner.reward(decision.id, True)
        with pytest.raises(InvalidArgumentError):
            learner.decide(allowed=5)  # type: ignore[arg-type]
        with pytest.raises(UnknownNameError):
            learner.reward(["not", "an", "id"], 1.0)  # type: ignore[arg-type]
        assert learner.decision(decision.id).rewards == {}
        assert learner.reward(decision.id, 6, signal="rating")


def test_ledger_show_on_a_damaged_store_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Item 4: `speechbandit ledger show` on a damaged SQLite store names it, no traceback."""
    from speechbandit.cli import main

    path = tmp_path / "store.db"
    _store(path, 20)
    whole = bytearray(path.read_bytes())
    whole[4096 : 4096 + 64] = bytes(64)  # the second page: part of the schema's tables
    path.write_bytes(bytes(whole))
    assert main(["ledger", "show", str(path)]) == 1
    err = capsys.readouterr().err
    assert str(path) in err and "Traceback" not in err


def test_a_policy_that_cannot_be_stored_leaves_no_store(tmp_path: Path, suffix: str) -> None:
    """A checkpoint with NaN in it is refused (by from_dict, and by the ledger); no file is left."""
    state = thompson().to_dict()
    state["state"]["last_update"] = math.nan
    with pytest.raises(InvalidArgumentError):
        ThompsonSampling.from_dict(state)

    class Tampered(ThompsonSampling):
        def to_dict(self) -> dict[str, Any]:
            stored = super().to_dict()
            stored["state"]["last_update"] = math.nan
            return stored

    with pytest.raises(InvalidArgumentError):
        Learner.open(tmp_path / f"s{suffix}", Tampered(SPEECH_ARMS, seed=1))
    assert list(tmp_path.iterdir()) == []
