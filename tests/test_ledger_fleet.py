"""A fleet robot's ledger in format 2 (issues 24/27): its ``fleet`` events are ordinary records,
sequenced and chained like any other, checked by ``verify``, and the O(tail) open hands the
``fleet`` steps after the latest checkpoint to the replay, on both backends."""

from __future__ import annotations

import json
import math
import sqlite3
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.fleet import FleetPolicy
from speechbandit.ledger import CorruptStoreError, open_store, replay
from speechbandit.ledger.events import FLEET, encode_event, fleet_event, strict_dumps

from .fleet_helpers import RedisServer


def shared(seed: int) -> ColdStart:
    return ColdStart(
        ThompsonSampling(SPEECH_ARMS, forgetting=0.98, seed=seed), pulls_per_arm=1, seed=seed
    )


def member(learner: Learner) -> FleetPolicy:
    policy = learner.policy
    found = policy if isinstance(policy, FleetPolicy) else policy.policy  # type: ignore[attr-defined]
    assert isinstance(found, FleetPolicy)
    return found


def run_pair(server: RedisServer, path: Path, other: Path) -> str:
    """Two robots past one cadence checkpoint, with fleet entries taken in after it."""
    a = Learner.open(path, shared(1), fleet=server.url, fleet_name="f", robot_id="a")
    b = Learner.open(other, shared(2), fleet=server.url, fleet_name="f", robot_id="b")
    try:
        for step in range(70):
            for learner in (a, b):
                learner.reward(learner.decide().id, float(step % 4 == 0))
            if step % 10 == 0 or step >= 65:
                assert a._attached[0].wait(timeout=30)
        assert a._attached[0].wait(timeout=30) and b._attached[0].wait(timeout=30)
        a.decide()  # logs what a took in last
        return json.dumps(member(a).to_dict(), sort_keys=True)
    finally:
        a.close()
        b.close()


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_fleet_events_are_chained_records_replayed_from_the_checkpoint(
    redis_server: RedisServer, tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f"a{suffix}"
    state = run_pair(redis_server, path, tmp_path / f"b{suffix}")
    store = open_store(path, readonly=True)
    try:
        records = list(store.events(checkpoints=True))
        count, _head = store.verify()  # every record's sequence number, CRC and chain link
        kinds = [event["type"] for _, event in records]
        carriers = [i for i, (_, event) in enumerate(records) if "checkpoint" in event]
        tail = store.snapshot().tail
    finally:
        store.close()
    assert count == len(records)
    assert carriers[-1] > 0  # a cadence checkpoint, not only the creation's
    assert "fleet" in kinds[: carriers[-1]] and "fleet" in kinds[carriers[-1] :]
    fleet_after = [seq for seq, event in records[carriers[-1] :] if event["type"] == "fleet"]
    assert [step.decision for step in tail if step.kind == FLEET] == fleet_after
    with Learner.open(path, readonly=True) as again:
        assert json.dumps(member(again).to_dict(), sort_keys=True) == state
        posteriors = again.posteriors()
    replayed = replay(path)  # the events from the start, fleet events applied in place
    assert replayed.posteriors() == posteriors  # type: ignore[attr-defined]


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_a_fleet_record_removed_before_the_checkpoint_is_named(
    redis_server: RedisServer, tmp_path: Path, suffix: str
) -> None:
    path = tmp_path / f"a{suffix}"
    run_pair(redis_server, path, tmp_path / f"b{suffix}")
    store = open_store(path, readonly=True)
    records = list(store.events(checkpoints=True))
    store.close()
    last = max(i for i, (_, event) in enumerate(records) if "checkpoint" in event)
    victim = next(i for i, (_, event) in enumerate(records[:last]) if event["type"] == "fleet")
    if suffix == ".db":
        with sqlite3.connect(path) as db:
            seq = records[victim][0]
            db.execute("DELETE FROM events WHERE seq = ?", (seq,))
            db.execute("DELETE FROM bodies WHERE seq = ?", (seq,))
        db.close()
    else:
        lines = path.read_bytes().splitlines(keepends=True)
        del lines[victim]
        path.write_bytes(b"".join(lines))
    with pytest.raises(CorruptStoreError):
        Learner.open(path, readonly=True).close()


def test_a_fleet_event_is_encoded_strictly() -> None:
    """A fleet event can hold a policy's stored form (a snapshot): never NaN as null."""
    event = fleet_event(1.0, "a", batches=[["snapshot", {"big": 2**70, "x": 0.1}]])
    assert encode_event(event) == strict_dumps(event)
    bad = fleet_event(1.0, "a", batches=[["snapshot", {"x": math.nan}]])
    with pytest.raises(ValueError, match="not JSON compliant"):
        encode_event(bad)
