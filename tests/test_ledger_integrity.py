"""Ledger integrity you can prove: sequence numbers, a hash chain, checkpoints that count.

Every record carries its sequence number inside its checksum and a link of a
hash chain over every record before it; every checkpoint records the count
and the chain head. Opening checks the whole log's continuity cheaply, so a
record removed from the middle (a JSON line deleted, an SQLite page that lost
a cell) is a CorruptStoreError naming it; ``speechbandit ledger verify`` walks
the whole chain. Stores of ledger format 1 (speechbandit 0.2) upgrade exactly.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path
from typing import Any

import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.cli import main
from speechbandit.ledger import CorruptStoreError, LegacyStoreError, replay, upgrade_store
from speechbandit.ledger import events as ledger_events
from speechbandit.ledger.events import GENESIS, decode_line, encode_line, reward_event
from speechbandit.ledger.store import open_store

FORMAT1 = Path(__file__).parent / "data" / "ledger_format1"
FORMAT1_STORES = ("thompson.db", "thompson.jsonl", "coldstart.db", "coldstart.jsonl")


class Clock:
    def __init__(self, start: float) -> None:
        self.now = start

    def __call__(self) -> float:
        self.now += 7.0
        return self.now


def _store(path: Path, decisions: int, *, cold: bool = False) -> None:
    policy: Any = ThompsonSampling(SPEECH_ARMS, seed=5)
    if cold:
        policy = ColdStart(policy, pulls_per_arm=3, seed=6)
    with Learner.open(path, policy, clock=Clock(1_700_000_000.0)) as learner:
        for visitor in range(decisions):
            decision = learner.decide({"visitor": visitor})
            learner.reward(decision.id, float(visitor % 3 == 0))


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# -- SQLite: a leaf page that lost a cell ---------------------------------------------


def _varint(data: bytes, at: int) -> tuple[int, int]:
    value = 0
    for i in range(9):
        byte = data[at + i]
        if i == 8:
            return (value << 8) | byte, at + 9
        value = (value << 7) | (byte & 0x7F)
        if byte < 0x80:
            return value, at + i + 1
    raise AssertionError("unreachable")


def _leaf_pages(data: bytes, root: int, page_size: int) -> list[int]:
    """The leaf pages of the table b-tree rooted at ``root``, in key order."""
    start = (root - 1) * page_size
    header = start + (100 if root == 1 else 0)
    kind = data[header]
    if kind == 0x0D:
        return [root]
    assert kind == 0x05, f"page {root} is not a table b-tree page ({kind:#x})"
    cells = int.from_bytes(data[header + 3 : header + 5], "big")
    right = int.from_bytes(data[header + 8 : header + 12], "big")
    pages = []
    for index in range(cells):
        pointer = int.from_bytes(data[header + 12 + 2 * index : header + 14 + 2 * index], "big")
        child = int.from_bytes(data[start + pointer : start + pointer + 4], "big")
        pages += _leaf_pages(data, child, page_size)
    return pages + _leaf_pages(data, right, page_size)


def _decrement_cell_count(path: Path, which: str) -> None:
    """Decrement the 2-byte cell count of a leaf page of the events table, in the file's bytes."""
    connection = sqlite3.connect(path)
    root = connection.execute("SELECT rootpage FROM sqlite_master WHERE name = 'events'").fetchone()
    connection.close()
    data = bytearray(path.read_bytes())
    page_size = int.from_bytes(data[16:18], "big")
    leaves = _leaf_pages(bytes(data), root[0], page_size)
    assert len(leaves) >= 3, "the test needs an events table of several leaf pages"
    page = leaves[len(leaves) // 2] if which == "middle" else leaves[-1]
    header = (page - 1) * page_size + (100 if page == 1 else 0)
    assert data[header] == 0x0D
    cells = int.from_bytes(data[header + 3 : header + 5], "big")
    assert cells > 1
    data[header + 3 : header + 5] = (cells - 1).to_bytes(2, "big")
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("which", ["middle", "last"])
def test_an_sqlite_leaf_page_that_lost_a_cell_is_corrupt(tmp_path: Path, which: str) -> None:
    """The hunt's edit: one less cell in a leaf page of events removes a record; refused."""
    path = tmp_path / "store.db"
    _store(path, 150)
    assert not Path(f"{path}-wal").exists()  # closed: every page is in the file itself
    _decrement_cell_count(path, which)
    before = _files(tmp_path)
    problem = r"record\(s\) \d+ missing" if which == "middle" else "body without its event"
    for readonly in (True, False):
        with pytest.raises(CorruptStoreError, match=problem) as caught:
            Learner.open(path, readonly=readonly)
        assert str(path) in str(caught.value)
    with pytest.raises(CorruptStoreError):
        replay(path)
    assert main(["ledger", "verify", str(path)]) == 1
    assert _files(tmp_path) == before


def test_sqlite_rows_deleted_anywhere_are_named(tmp_path: Path) -> None:
    """A row deleted from events (and its body) before or after the checkpoint: named."""
    path = tmp_path / "store.db"
    _store(path, 100)  # a checkpoint at the 64th decision: seq 128
    pristine = path.read_bytes()
    for seq in (5, 140):
        path.write_bytes(pristine)
        connection = sqlite3.connect(path)
        connection.execute("DELETE FROM events WHERE seq = ?", (seq,))
        connection.execute("DELETE FROM bodies WHERE seq = ?", (seq,))
        connection.commit()
        connection.close()
        with pytest.raises(CorruptStoreError, match=rf"event {seq + 1}: record {seq + 1} follows"):
            Learner.open(path, readonly=True)


def test_an_sqlite_change_before_the_checkpoint_is_found_by_verify(tmp_path: Path) -> None:
    """Open checks the tail's rows; ``ledger verify`` checks every one, and names it."""
    path = tmp_path / "store.db"
    _store(path, 100)
    assert main(["ledger", "verify", str(path)]) == 0
    connection = sqlite3.connect(path)
    connection.execute("UPDATE events SET value = 1.0 - value WHERE seq = 3")
    connection.commit()
    connection.close()
    store = open_store(path, readonly=True)
    try:
        with pytest.raises(CorruptStoreError, match="event 3: the row's checksum"):
            store.verify()
    finally:
        store.close()
    assert main(["ledger", "verify", str(path)]) == 1


# -- JSON Lines: a line removed, moved, repeated ----------------------------------------


def test_a_jsonl_record_removed_from_the_middle_is_corrupt(tmp_path: Path) -> None:
    """A deleted line anywhere (before the latest checkpoint too) names the line after it."""
    path = tmp_path / "store.jsonl"
    _store(path, 100)
    lines = path.read_bytes().splitlines(keepends=True)
    for index in (10, 150, len(lines) - 2):
        path.write_bytes(b"".join(lines[:index] + lines[index + 1 :]))
        before = path.read_bytes()
        message = rf"store.jsonl:{index + 1}: record {index + 2} follows record {index}"
        for readonly in (True, False):
            with pytest.raises(CorruptStoreError, match=message):
                Learner.open(path, readonly=readonly)
        assert path.read_bytes() == before
        assert main(["ledger", "verify", str(path)]) == 1


def test_jsonl_records_moved_are_corrupt(tmp_path: Path) -> None:
    """Two lines swapped: the first one out of place is named."""
    path = tmp_path / "store.jsonl"
    _store(path, 20)
    lines = path.read_bytes().splitlines(keepends=True)
    lines[5], lines[6] = lines[6], lines[5]
    path.write_bytes(b"".join(lines))
    with pytest.raises(CorruptStoreError, match=r"store.jsonl:6: record 7 follows record 5"):
        Learner.open(path, readonly=True)


def test_a_jsonl_record_replaced_by_a_valid_one_breaks_the_chain(tmp_path: Path) -> None:
    """A line rewritten with its sequence number and a valid CRC, but no chain: named."""
    path = tmp_path / "store.jsonl"
    _store(path, 6)
    lines = path.read_bytes().splitlines(keepends=True)
    index = next(i for i, line in enumerate(lines) if b'"type":"reward"' in line and i > 3)
    event = decode_line(lines[index], "test")
    seq = event.pop("seq")
    del event["chain"], event["crc"]
    event["source"] = "forged"
    lines[index] = encode_line(event, seq, GENESIS)[0]  # a link that is not the chain's
    path.write_bytes(b"".join(lines))
    with pytest.raises(CorruptStoreError, match=rf"store.jsonl:{index + 1}: the hash chain breaks"):
        Learner.open(path, readonly=True)


# -- ledger verify ----------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_ledger_verify_walks_the_whole_chain(
    tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """``ledger verify`` reports the records and the chain head; both backends agree."""
    path = tmp_path / f"store{suffix}"
    _store(path, 70)
    assert main(["ledger", "verify", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: 141 records, chain intact (head " in out
    assert "70 decisions" in out


def test_the_checkpoint_records_the_count_and_the_chain_head(tmp_path: Path) -> None:
    """The SQLite checkpoints table holds each checkpoint's count and the chain link there."""
    path = tmp_path / "store.db"
    _store(path, 70)
    connection = sqlite3.connect(path)
    rows = connection.execute(
        "SELECT c.seq, c.count, c.head, e.chain FROM checkpoints c JOIN events e USING (seq)"
    ).fetchall()
    connection.close()
    assert [row[0] for row in rows] == [1, 128]  # created; the 64th decision
    assert all(seq == count and head == chain for seq, count, head, chain in rows)


# -- the encoders ---------------------------------------------------------------------


def test_the_stdlib_fallback_writes_the_same_format(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without orjson the same bytes (no float exponent here); either reads the other's store."""
    event = reward_event(
        1_700_000_000.25, "r1", decision_id="X" * 26, arm="SC", signal="R_u", value=1.0,
        source="tablet é", learn=True,
    )  # fmt: skip
    fast = encode_line(event, 7, GENESIS)
    assert ledger_events._orjson is not None
    paths = {}
    for name in ("fast", "stdlib"):
        if name == "stdlib":
            monkeypatch.setattr(ledger_events, "_orjson", None)
            assert encode_line(event, 7, GENESIS) == fast
        for suffix in (".db", ".jsonl"):
            paths[name, suffix] = tmp_path / f"{name}{suffix}"
            _store(paths[name, suffix], 70, cold=True)
    monkeypatch.undo()
    for suffix in (".db", ".jsonl"):
        with Learner.open(paths["fast", suffix], readonly=True) as fast_learner:
            with Learner.open(paths["stdlib", suffix], readonly=True) as slow_learner:
                assert fast_learner.posteriors() == slow_learner.posteriors()
                assert fast_learner.policy.to_dict() == slow_learner.policy.to_dict()
    # The same events, record for record (only the decision ids' random node differs).
    stored = [
        [
            {k: v for k, v in decode_line(line, "t").items() if k not in ("id", "chain", "crc")}
            for line in paths[name, ".jsonl"].read_bytes().splitlines(keepends=True)
        ]
        for name in ("fast", "stdlib")
    ]
    assert stored[0] == stored[1]


# -- replay() of a ColdStart store ------------------------------------------------------


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_replay_of_a_cold_start_counts_its_pulls(tmp_path: Path, suffix: str) -> None:
    """Item 9: replay() gives the cold start's remaining counts the live learner has."""
    path = tmp_path / f"cold{suffix}"
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=4, seed=2)
    with Learner.open(path, policy) as learner:
        for visitor in range(11):
            learner.reward(learner.decide().id, float(visitor % 2))
        learner.remove_arm("SC")  # an arm event: the pulls before it are counted first
        for _ in range(5):
            learner.reward(learner.decide().id, 1.0)
        live = learner.policy
        assert isinstance(live, ColdStart)
        remaining, posteriors = live.remaining(), learner.posteriors()
    rebuilt = replay(path)
    assert isinstance(rebuilt, ColdStart)
    assert rebuilt.remaining() == remaining
    assert rebuilt.posteriors() == posteriors
    assert 0 < sum(remaining.values()) < 4 * 5  # pulls counted, some left


# -- ledger format 1 (speechbandit 0.2) -------------------------------------------------

EXPECTED_FORMAT1 = json.loads((FORMAT1 / "continuation.json").read_text())


@pytest.mark.parametrize("name", FORMAT1_STORES)
def test_a_format_1_store_is_refused_naming_the_upgrade(tmp_path: Path, name: str) -> None:
    """Opening a 0.2 store says which format it is and the command, and writes nothing."""
    path = tmp_path / name
    shutil.copyfile(FORMAT1 / name, path)
    before = _files(tmp_path)
    for readonly in (True, False):
        with pytest.raises(LegacyStoreError, match="ledger format 1") as caught:
            Learner.open(path, readonly=readonly)
        assert f"speechbandit ledger upgrade {path} " in str(caught.value)
    assert _files(tmp_path) == before


@pytest.mark.parametrize("name", FORMAT1_STORES)
@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_a_format_1_store_upgrades_exactly(tmp_path: Path, name: str, suffix: str) -> None:
    """Upgraded, the store resumes exactly as 0.2 resumed it: state, pending, next choices."""
    old = tmp_path / name
    shutil.copyfile(FORMAT1 / name, old)
    before = old.read_bytes()
    new = tmp_path / f"upgraded{suffix}"
    count = upgrade_store(old, new)
    assert old.read_bytes() == before
    expected = EXPECTED_FORMAT1[name]
    assert count == len((FORMAT1 / name.replace(".db", ".jsonl")).read_bytes().splitlines())
    assert main(["ledger", "verify", str(new)]) == 0
    clock = Clock(1_750_000_000.0 + 10_000.0)
    with Learner.open(new, clock=clock, robot_id="fixture") as learner:
        assert len(learner) == expected["decisions"]
        assert learner.pending_ids() == expected["pending"]
        posteriors = {k: [b.alpha, b.beta] for k, b in learner.posteriors().items()}
        assert posteriors == expected["posteriors"]
        assert learner.policy.to_dict() == expected["state_at_open"]
        steps = []
        for visitor in range(10):
            decision = learner.decide({"visitor": 1000 + visitor})
            learner.reward(decision.id, float(visitor % 2))
            steps.append({"arm": decision.arm.name, "propensities": decision.propensities})
    assert steps == expected["steps"]
