"""The decision ledger: decisions, rewards (late, duplicated, missing), resume, export, CLI."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from datetime import UTC, timedelta
from pathlib import Path
from typing import Any

import pytest

from speechbandit import (
    KLUCB,
    SPEECH_ARMS,
    UCB1,
    ColdStart,
    Decision,
    InvalidArgumentError,
    InvalidRewardError,
    Learner,
    NamedArm,
    ThompsonSampling,
    Uniform,
    UnknownArmError,
)
from speechbandit.cli import main
from speechbandit.errors import (
    ClosedError,
    CorruptStoreError,
    InvalidStateError,
    LedgerError,
    ReadOnlyError,
    StoreLockedError,
    TornRecordWarning,
    UnknownNameError,
)
from speechbandit.ledger import export_csv, interactions, replay
from speechbandit.ledger.ids import DecisionIds, id_time


class Clock:
    """A settable clock, in seconds since the epoch."""

    def __init__(self, now: float = 1_700_000_000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


@pytest.fixture(params=[".db", ".jsonl"])
def path(request: pytest.FixtureRequest, tmp_path: Path) -> Path:
    """A store path for each backend."""
    return tmp_path / f"store{request.param}"


def thompson(seed: int = 1, **options: Any) -> ThompsonSampling:
    """The field study's policy."""
    return ThompsonSampling(SPEECH_ARMS, seed=seed, **options)


def posteriors_of(policy: Any) -> dict[str, Any]:
    """A replayed policy's posteriors by arm name."""
    return {arm.name: policy.posterior(arm) for arm in policy.arms}


# -- decisions ----------------------------------------------------------------


def test_decision_records_arm_propensity_posteriors_and_phase(path: Path) -> None:
    """decide returns the arm, its exact propensity, the prior snapshot and the phase."""
    twin = ColdStart(thompson(3), pulls_per_arm=1, seed=4)
    reference = ColdStart(thompson(3), pulls_per_arm=1, seed=4)
    with Learner.open(path, twin, robot_id="sota-1", clock=Clock()) as learner:
        first = learner.decide({"visitors": 2, "noise": "loud"})
        expected = reference.propensities()
        assert first.arm == reference.select()
        assert first.propensity == expected[first.arm.name]
        assert first.propensities == expected
        assert first.cold_start and first.phase == "cold_start"
        assert first.posteriors == {arm.name: reference.posterior(arm) for arm in SPEECH_ARMS}
        assert first.context == {"visitors": 2, "noise": "loud"}
        assert first.policy == "cold-start" and first.policy_config == json.loads(
            json.dumps(reference.config())
        )
        assert first.robot_id == "sota-1" and first.learn_from == "R_u"
        assert first.timestamp.tzinfo is UTC and first.timestamp.timestamp() == 1_700_000_000.0
        for _ in range(5):
            learner.decide()
        assert not learner.decide().cold_start
        assert learner.decision(first.id) == first


def test_thompson_propensity_is_the_exact_quadrature(path: Path) -> None:
    """After learning, a decision's propensity is the quadrature value, not a uniform guess."""
    reference = thompson(5)
    with Learner.open(path, thompson(5)) as learner:
        for step in range(12):
            decision = learner.decide()
            expected = reference.propensities()
            assert reference.select() == decision.arm
            assert decision.propensity == expected[decision.arm.name]
            assert sum(decision.propensities.values()) == pytest.approx(1.0)
            learner.reward(decision.id, float(step % 2))
            reference.update(decision.arm, float(step % 2), timestamp=0.0)
    assert len({round(p, 6) for p in decision.propensities.values()}) > 1


def test_allowed_restricts_choice_and_zeroes_other_propensities(path: Path) -> None:
    """decide(allowed=...) only plays allowed arms; the others have propensity 0."""
    with Learner.open(path, thompson()) as learner:
        for _ in range(5):
            decision = learner.decide(allowed=["SC", "FD"])
            assert decision.arm.name in {"SC", "FD"}
            assert decision.propensities["NC"] == 0.0
        with pytest.raises(UnknownArmError):
            learner.decide(allowed=["XX"])
        assert len(learner) == 5


def test_ids_are_unique_and_sorted_by_time_across_restarts(path: Path) -> None:
    """Ids made in one millisecond, and after a restart with the clock gone back, keep order."""
    clock = Clock()
    with Learner.open(path, thompson(), clock=clock) as learner:
        ids = [learner.decide().id for _ in range(20)]
    clock.now -= 5.0
    with Learner.open(path, clock=clock) as learner:
        ids += [learner.decide().id for _ in range(5)]
        assert learner.decision_ids() == ids
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert id_time(ids[0]) == 1_700_000_000.0


def test_id_generator_orders_within_a_millisecond_and_parses() -> None:
    """DecisionIds increases strictly at a fixed time; id_time reads the time back; bad ids fail."""
    ids = DecisionIds(node=7)
    made = [ids.next(12.3456) for _ in range(1000)]
    assert made == sorted(made) and len(set(made)) == 1000
    assert id_time(made[-1]) == 12.345
    other = DecisionIds(node=8).next(12.3456)
    assert other not in made
    assert DecisionIds(after=made[-1], node=9).next(0.0) > made[-1]
    for bad in ["", "x" * 26, "8" + "0" * 25, 5]:
        with pytest.raises(InvalidArgumentError):
            id_time(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "context",
    [[1, 2], {"a": float("nan")}, {"a": object()}, {1: "x"}, {"a": {2: 3}}],
    ids=["list", "nan", "object", "int-key", "nested-int-key"],
)
def test_context_must_be_a_json_ready_mapping(path: Path, context: Any) -> None:
    """A context that cannot be stored as JSON is refused, and nothing is decided."""
    with Learner.open(path, thompson()) as learner:
        state = learner.policy.to_dict()
        with pytest.raises(InvalidArgumentError):
            learner.decide(context)
        assert len(learner) == 0 and learner.policy.to_dict() == state


def test_other_policies_without_posteriors(path: Path) -> None:
    """UCB1, KL-UCB, Uniform and a cold start around UCB1 work; their snapshot is empty."""
    for number, policy in enumerate(
        [UCB1(SPEECH_ARMS, seed=1), KLUCB(SPEECH_ARMS, seed=1), Uniform(SPEECH_ARMS, seed=1)]
        + [ColdStart(UCB1(SPEECH_ARMS, seed=1), pulls_per_arm=1, seed=1)]
    ):
        store = path.with_name(f"{number}{path.suffix}")
        with Learner.open(store, policy) as learner:
            for step in range(8):
                decision = learner.decide()
                assert decision.posteriors == {}
                learner.reward(decision.id, step % 2)
            state = learner.policy.to_dict()
            with pytest.raises(InvalidArgumentError):
                learner.posterior("SC")
        with Learner.open(store) as resumed:
            assert resumed.policy.to_dict() == state


# -- rewards ------------------------------------------------------------------


def test_only_the_learn_from_signal_updates_the_policy(path: Path) -> None:
    """R_u updates the posterior; R_c, R_t and a 1-7 rating are stored beside it."""
    with Learner.open(path, thompson()) as learner:
        decision = learner.decide()
        before = learner.posterior(decision.arm)
        assert learner.reward(decision.id, 1.0, signal="R_c", source="observers")
        assert learner.reward(decision.id, 6, signal="rating", source="tablet")
        assert learner.reward(decision.id, 0.5, signal="R_t")
        assert learner.posterior(decision.arm) == before
        assert learner.pending_ids() == [decision.id]
        assert learner.reward(decision.id, 0.0)
        assert learner.posterior(decision.arm) == type(before)(before.alpha, before.beta + 1.0)
        assert learner.pending_ids() == []
        stored = learner.decision(decision.id).rewards
        assert {name: r.value for name, r in stored.items()} == {
            "R_c": 1.0,
            "rating": 6.0,
            "R_t": 0.5,
            "R_u": 0.0,
        }
        assert stored["rating"].source == "tablet" and stored["R_u"].source is None
        assert learner.signals == ("R_c", "R_t", "R_u", "rating")


def test_learn_from_another_signal(path: Path) -> None:
    """learn_from='R_c' learns from R_c; R_u is then only stored."""
    with Learner.open(path, thompson(), learn_from="R_c") as learner:
        decision = learner.decide()
        before = learner.posterior(decision.arm)
        learner.reward(decision.id, 1.0, signal="R_u")
        assert learner.posterior(decision.arm) == before
        learner.reward(decision.id, 1.0)  # the default signal is learn_from
        assert learner.posterior(decision.arm).alpha == before.alpha + 1.0
        assert set(learner.decision(decision.id).rewards) == {"R_u", "R_c"}


def test_duplicate_reward_is_acknowledged_once_and_ignored_after(path: Path) -> None:
    """The same (id, signal, value) twice: stored once, learnt once, the second returns False."""
    with Learner.open(path, thompson()) as learner:
        decision = learner.decide()
        assert learner.reward(decision.id, 1.0) is True
        after = learner.posterior(decision.arm)
        assert learner.reward(decision.id, 1.0, source="retry") is False
        assert learner.reward(decision.id, 1) is False
        assert learner.posterior(decision.arm) == after
    with Learner.open(path) as learner:
        assert learner.reward(decision.id, 1.0) is False
        assert learner.posterior(decision.arm) == after
    rewards = [e for _, e in _events(path) if e["type"] == "reward"]
    assert len(rewards) == 1


def test_conflicting_reward_is_refused_and_changes_nothing(path: Path) -> None:
    """A second, different value for one decision and signal is an error; nothing is stored."""
    with Learner.open(path, thompson()) as learner:
        decision = learner.decide()
        learner.reward(decision.id, 1.0)
        learner.reward(decision.id, 5, signal="rating")
        state = learner.policy.to_dict()
        with pytest.raises(InvalidStateError, match="already has R_u=1.0"):
            learner.reward(decision.id, 0.0)
        with pytest.raises(InvalidStateError, match="rating"):
            learner.reward(decision.id, 4, signal="rating")
        assert learner.policy.to_dict() == state
        assert learner.decision(decision.id).rewards["rating"].value == 5.0
    assert len([e for _, e in _events(path) if e["type"] == "reward"]) == 2


def test_unknown_id_and_bad_values_are_errors_that_change_nothing(path: Path) -> None:
    """Unknown ids, values outside [0, 1] for learn_from, NaN anywhere, bad signals: refused."""
    with Learner.open(path, thompson()) as learner:
        decision = learner.decide()
        state = learner.policy.to_dict()
        for bad_id in ["01ARZ3NDEKTSV4RRFFQ69G5FAV", "", None, 3]:
            with pytest.raises(UnknownNameError):
                learner.reward(bad_id, 1.0)  # type: ignore[arg-type]
        for value in [1.5, -0.1, float("nan"), float("inf"), "1", None]:
            with pytest.raises(InvalidRewardError):
                learner.reward(decision.id, value)  # type: ignore[arg-type]
        for value in [float("nan"), float("-inf"), "7"]:
            with pytest.raises(InvalidRewardError):
                learner.reward(decision.id, value, signal="rating")  # type: ignore[arg-type]
        for signal in ["", "arm", "propensity", 3]:
            with pytest.raises(InvalidArgumentError):
                learner.reward(decision.id, 1.0, signal=signal)  # type: ignore[arg-type]
        with pytest.raises(InvalidArgumentError):
            learner.reward(decision.id, 1.0, source=5)  # type: ignore[arg-type]
        with pytest.raises(UnknownNameError):
            learner.decision("nope")
        assert learner.policy.to_dict() == state
        assert learner.decision(decision.id).rewards == {}
        assert learner.pending_ids() == [decision.id]


def test_late_rewards_in_any_order_resume_exactly(path: Path) -> None:
    """Rewards arriving out of order, across restarts, rebuild the live policy bit for bit."""
    clock = Clock()
    policy = ColdStart(thompson(7, forgetting=0.95, half_life=3600.0), pulls_per_arm=1, seed=8)
    with Learner.open(path, policy, clock=clock) as learner:
        ids = []
        for _ in range(30):
            clock.now += 97.0
            ids.append(learner.decide().id)
        for position in [5, 29, 0, 17, 3, 11, 28, 2]:
            clock.now += 1800.0
            learner.reward(ids[position], (position % 3) / 2)
        live = learner.policy.to_dict()
    with Learner.open(path, clock=clock) as learner:
        assert learner.policy.to_dict() == live
        for position in [1, 4, 27]:
            clock.now += 600.0
            learner.reward(ids[position], 1.0)
        clock.now += 60.0
        later = learner.decide()
        live = learner.policy.to_dict()
        pending = learner.pending_ids()
    assert later.id not in ids and pending[-1] == later.id and len(pending) == 31 - 11
    with Learner.open(path, clock=clock) as learner:
        assert learner.policy.to_dict() == live
        assert learner.pending_ids() == pending
    with Learner.open(path, readonly=True) as reader:
        assert posteriors_of(replay(path)) == reader.posteriors()


def test_resumed_learner_continues_the_same_random_sequence(path: Path) -> None:
    """Closing and reopening between every step gives the choices of one uninterrupted run."""
    straight = path.with_name("straight" + path.suffix)
    with Learner.open(straight, thompson(11), clock=Clock()) as learner:
        expected = []
        for step in range(15):
            decision = learner.decide()
            learner.reward(decision.id, float(step % 3 == 0))
            expected.append(decision.arm.name)
    chosen = []
    Learner.open(path, thompson(11), clock=Clock()).close()
    for step in range(15):
        with Learner.open(path, clock=Clock()) as learner:
            decision = learner.decide()
        with Learner.open(path, clock=Clock()) as learner:
            learner.reward(decision.id, float(step % 3 == 0))
        chosen.append(decision.arm.name)
    assert chosen == expected


# -- reward timeout -------------------------------------------------------------


def test_timeout_closes_as_no_reward(path: Path) -> None:
    """After reward_timeout a decision is closed without update; a reward for it is an error."""
    clock = Clock()
    with Learner.open(path, thompson(), reward_timeout=60.0, clock=clock) as learner:
        old = learner.decide()
        clock.now += 30.0
        young = learner.decide()
        before = learner.posteriors()
        clock.now += 31.0
        assert learner.pending_ids() == [young.id]
        assert learner.expired_ids() == [old.id]
        assert learner.posteriors() == before
        with pytest.raises(InvalidStateError, match="no_reward"):
            learner.reward(old.id, 1.0)
        with pytest.raises(InvalidStateError):
            learner.reward(old.id, 3, signal="rating")
        assert learner.reward(young.id, 1.0)
        assert learner.decision(old.id).expired == "no_reward"
        assert learner.decision(old.id).rewards == {}
    expiries = [e for _, e in _events(path) if e["type"] == "expiry"]
    assert [(e["id"], e["outcome"], e["learn"]) for e in expiries] == [(old.id, "no_reward", False)]
    with Learner.open(path, clock=clock) as learner:
        assert learner.reward_timeout == 60.0 and learner.expired_ids() == [old.id]


def test_timeout_as_failure_updates_with_zero_and_replays(path: Path) -> None:
    """timeout_outcome='failure' adds a 0 reward at closing time; the resume matches."""
    clock = Clock()
    with Learner.open(
        path,
        thompson(half_life=900.0),
        reward_timeout=timedelta(minutes=1),
        timeout_outcome="failure",
        clock=clock,
    ) as learner:
        decision = learner.decide()
        before = learner.posterior(decision.arm)
        clock.now += 61.0
        assert learner.pending_ids() == []
        assert learner.posterior(decision.arm).beta == before.beta + 1.0
        live = learner.policy.to_dict()
    with Learner.open(path, clock=clock) as learner:
        assert learner.policy.to_dict() == live
    assert posteriors_of(replay(path)) == posteriors_of(learner.policy)


def test_timeout_applies_on_open_and_can_be_changed(path: Path) -> None:
    """Decisions that expired while no learner ran are closed on open; inf turns it off."""
    clock = Clock()
    with Learner.open(path, thompson(), clock=clock) as learner:
        first = learner.decide()
    clock.now += 7200.0
    with Learner.open(path, reward_timeout=3600, clock=clock) as learner:
        assert learner.expired_ids() == [first.id]
        second = learner.decide()
    clock.now += 7200.0
    with Learner.open(path, reward_timeout=math.inf, clock=clock) as learner:
        assert learner.reward_timeout is None
        assert learner.pending_ids() == [second.id]
    reasons = [e["reason"] for _, e in _events(path) if e["type"] == "config"]
    assert reasons == ["created", "options", "options"]


def test_changing_learn_from_on_resume(path: Path) -> None:
    """A new learn_from applies from its config event on: the new signal learns, once."""
    clock = Clock()
    with Learner.open(
        path, thompson(), reward_timeout=60.0, timeout_outcome="failure", clock=clock
    ) as learner:
        early = learner.decide()
        learner.reward(early.id, 1.0)
        waiting = learner.decide()
    with Learner.open(path, learn_from="R_c", clock=clock) as learner:
        assert learner.learn_from == "R_c" and learner.pending_ids() == [waiting.id]
        before = learner.posterior(early.arm)
        learner.reward(early.id, 1.0, signal="R_c")  # learns: R_c is the signal now
        assert learner.posterior(early.arm).alpha == before.alpha + 1.0
        learner.reward(waiting.id, 0.0)  # R_c, learns and closes the decision
        clock.now += 120.0
        assert learner.pending_ids() == [] and learner.expired_ids() == []
        learner.reward(waiting.id, 1.0, signal="R_u")  # stored only
        live = learner.policy.to_dict()
        assert learner.decision(waiting.id).learn_from == "R_u"
    with Learner.open(path, clock=clock) as learner:
        assert learner.policy.to_dict() == live and learner.learn_from == "R_c"
    assert posteriors_of(replay(path)) == posteriors_of(learner.policy)
    assert [row["condition"] for row in interactions(path)] == ["R_u", "R_u"]


@pytest.mark.parametrize(
    "options",
    [
        {"reward_timeout": 0},
        {"reward_timeout": -5.0},
        {"reward_timeout": float("nan")},
        {"reward_timeout": "1h"},
        {"timeout_outcome": "fail"},
        {"learn_from": ""},
        {"learn_from": "arm"},
        {"robot_id": ""},
        {"clock": 5},
    ],
)
def test_open_rejects_bad_options(path: Path, options: dict[str, Any]) -> None:
    """Bad open options are errors, and no store is created."""
    with pytest.raises(InvalidArgumentError):
        Learner.open(path, thompson(), **options)
    assert not path.exists()


# -- resuming, policy checks, arms ----------------------------------------------


def test_open_needs_a_policy_for_a_new_store_and_checks_it_after(path: Path) -> None:
    """A new store needs a policy; a resumed one checks the given policy's configuration."""
    with pytest.raises(InvalidArgumentError, match="pass policy="):
        Learner.open(path)
    with pytest.raises(InvalidArgumentError):
        Learner.open(path, policy="thompson")  # type: ignore[arg-type]
    with Learner.open(path, thompson()) as learner:
        learner.reward(learner.decide().id, 1.0)
        live = learner.policy.to_dict()
    with Learner.open(path, thompson(seed=99)) as learner:  # same config: the stored state wins
        assert learner.policy.to_dict() == live
    with pytest.raises(InvalidStateError, match="forgetting"):
        Learner.open(path, thompson(forgetting=0.9))
    with pytest.raises(InvalidStateError, match="ucb1"):
        Learner.open(path, UCB1(SPEECH_ARMS))
    with Learner.open(path, thompson(forgetting=0.9), replace_policy=True) as learner:
        assert learner.policy.forgetting == 0.9  # type: ignore[attr-defined]
        learner.reward(learner.decide().id, 1.0)
        live = learner.policy.to_dict()
    with Learner.open(path) as learner:
        assert learner.policy.to_dict() == live
    assert posteriors_of(replay(path)) == posteriors_of(learner.policy)


def test_arms_added_and_removed_are_events(path: Path) -> None:
    """Arm changes are logged; rewards for a removed arm's decisions are stored, not learnt."""
    with Learner.open(path, thompson()) as learner:
        keep = learner.decide(allowed=["SC"])
        learner.add_arm(NamedArm("whisper"), prior=(2.0, 2.0))
        whispered = learner.decide(allowed=["whisper"])
        learner.remove_arm("SC")
        assert learner.reward(keep.id, 1.0)
        assert learner.pending_ids() == [whispered.id]
        learner.reward(whispered.id, 1.0)
        with pytest.raises(UnknownArmError):
            learner.remove_arm("SC")
        with pytest.raises(InvalidArgumentError):
            learner.add_arm(NamedArm("loud"), prior=(float("nan"), 1.0))
        live = learner.policy.to_dict()
    with Learner.open(path) as learner:
        assert learner.policy.to_dict() == live
        assert learner.posterior("whisper") == type(learner.posterior("SD"))(3.0, 2.0)
        assert learner.decision(keep.id).arm.name == "SC"
    assert posteriors_of(replay(path)) == posteriors_of(learner.policy)


# -- one writer, many readers --------------------------------------------------


def test_a_second_writer_is_refused_and_readers_read_meanwhile(path: Path) -> None:
    """A second writer (here or in another process) gets StoreLockedError; readers see the data."""
    with Learner.open(path, thompson()) as writer:
        decision = writer.decide()
        with pytest.raises(StoreLockedError, match="open for writing"):
            Learner.open(path)
        script = (
            "import sys\nfrom speechbandit import Learner\n"
            "from speechbandit.ledger import StoreLockedError\n"
            "try:\n    Learner.open(sys.argv[1])\nexcept StoreLockedError as e:\n"
            "    print('locked', e)\n"
        )
        other = subprocess.run(
            [sys.executable, "-c", script, str(path)], capture_output=True, text=True, check=True
        )
        assert other.stdout.startswith("locked") and "readonly=True" in other.stdout
        with Learner.open(path, readonly=True) as reader:
            assert reader.pending_ids() == [decision.id]
            for write in (reader.decide, lambda: reader.reward(decision.id, 1.0)):
                with pytest.raises(ReadOnlyError):
                    write()
            with pytest.raises(ReadOnlyError):
                reader.add_arm(NamedArm("x"))
            writer.reward(decision.id, 1.0)
            assert interactions(path)[0]["R_u"] == 1.0
        with pytest.raises(ReadOnlyError):
            Learner.open(path, readonly=True, learn_from="R_c")
    with Learner.open(path) as again:
        assert again.pending_ids() == []


def test_closed_learner_refuses_calls(path: Path) -> None:
    """Calls on a closed learner raise ClosedError; close is idempotent."""
    learner = Learner.open(path, thompson())
    learner.close()
    learner.close()
    assert learner.closed
    with pytest.raises(ClosedError):
        learner.decide()
    with pytest.raises(InvalidArgumentError):
        Learner.open(path.with_name("nothing" + path.suffix), readonly=True)
    with pytest.raises(InvalidArgumentError, match="store type"):
        Learner.open(path.with_name("store.txt"), thompson())


def test_a_failed_write_closes_the_learner_and_reopening_recovers(tmp_path: Path) -> None:
    """When the disk refuses a write, the call raises, the learner stops, nothing is half-done."""
    path = tmp_path / "failing.jsonl"
    learner = Learner.open(path, thompson())
    kept = learner.decide()
    learner.reward(kept.id, 1.0)
    state = learner.policy.to_dict()
    store = learner._store
    assert store is not None
    os.close(store._file.fd)  # type: ignore[attr-defined]  # the file descriptor goes bad
    with pytest.raises(LedgerError, match="cannot"):
        learner.decide()
    assert learner.closed
    with pytest.raises(ClosedError):
        learner.reward(kept.id, 1.0)
    with Learner.open(path) as again:
        assert again.decision_ids() == [kept.id]
        assert again.policy.to_dict() == state


# -- corrupt files ---------------------------------------------------------------


def test_jsonl_torn_last_line_is_skipped_with_a_warning_and_cut_by_the_writer(
    tmp_path: Path,
) -> None:
    """A half-written last line: readers warn and skip it, the next writer cuts it off."""
    path = tmp_path / "torn.jsonl"
    with Learner.open(path, thompson()) as learner:
        kept = learner.decide()
        learner.reward(kept.id, 1.0)
        lost = learner.decide()
    whole = path.read_bytes()
    last = whole.rstrip(b"\n").rfind(b"\n") + 1
    path.write_bytes(whole[: last + (len(whole) - last) // 2])
    with pytest.warns(TornRecordWarning, match=r"torn.jsonl:4: skipping"):
        rows = interactions(path)
    assert [row["decision_id"] for row in rows] == [kept.id]
    with pytest.warns(TornRecordWarning, match="cut off"):
        learner = Learner.open(path)
    with learner:
        assert learner.decision_ids() == [kept.id]
        assert lost.id not in learner.decision_ids()
        learner.decide()
    assert len(interactions(path)) == 2  # and no warning now


def test_jsonl_corruption_before_the_end_names_the_line(tmp_path: Path) -> None:
    """A bad line that is not the last one is a CorruptStoreError naming it."""
    path = tmp_path / "bad.jsonl"
    with Learner.open(path, thompson()) as learner:
        for _ in range(3):
            learner.decide()
    lines = path.read_bytes().splitlines(keepends=True)
    for broken in [b'{"v": 1, "type": "decis\n', b"\n", b'{"v": 2}\n', b"[1]\n"]:
        path.write_bytes(b"".join([*lines[:2], broken, *lines[3:]]))
        with pytest.raises(CorruptStoreError, match=r"bad.jsonl:3"):
            Learner.open(path, readonly=True)
        with pytest.raises(CorruptStoreError, match=r"bad.jsonl:3"):
            Learner.open(path)
    path.write_bytes(b"".join(lines[1:]))
    with pytest.raises(CorruptStoreError, match="config"):
        Learner.open(path, readonly=True)


def test_sqlite_non_ledger_files_are_clear_errors(tmp_path: Path) -> None:
    """A .db that is not SQLite, or not a ledger, or has a bad row: CorruptStoreError."""
    garbage = tmp_path / "garbage.db"
    garbage.write_bytes(b"this is not a database" * 100)
    with pytest.raises(CorruptStoreError, match="not a readable SQLite store"):
        Learner.open(garbage, thompson())
    assert garbage.read_bytes() == b"this is not a database" * 100
    import sqlite3

    other = tmp_path / "other.db"
    sqlite3.connect(other).executescript("CREATE TABLE meta (key TEXT, value TEXT);")
    with pytest.raises(CorruptStoreError, match="not a speechbandit ledger"):
        Learner.open(other, thompson())
    tables = sqlite3.connect(other).execute("SELECT name FROM sqlite_master").fetchall()
    assert tables == [("meta",)]  # left untouched
    path = tmp_path / "rows.db"
    with Learner.open(path, thompson()) as learner:
        learner.decide()
    connection = sqlite3.connect(path)
    connection.execute("UPDATE events SET type = 'bogus' WHERE seq = 2")
    connection.commit()
    connection.close()
    with pytest.raises(CorruptStoreError, match="event 2"):
        Learner.open(path, readonly=True)


# -- export and CLI --------------------------------------------------------------


def test_export_csv_writes_the_interaction_table(path: Path, tmp_path: Path) -> None:
    """One row per decision: fixed columns, every signal, every context key (clashes prefixed)."""
    clock = Clock()
    policy = ColdStart(thompson(), pulls_per_arm=1, seed=3)
    with Learner.open(path, policy, reward_timeout=100.0, clock=clock) as learner:
        first = learner.decide({"visitors": 2, "arm": "left"})
        learner.reward(first.id, 1.0, source="observers")
        learner.reward(first.id, 7, signal="rating")
        second = learner.decide({"noise_db": 61.5, "tags": ["kids"]})
        clock.now += 200.0
        third = learner.decide()
        for _ in range(6):
            learner.reward(learner.decide().id, 0.0, signal="R_c")
        count = learner.export_csv(tmp_path / "table.csv")
    assert count == 9
    with (tmp_path / "table.csv").open(newline="") as file:
        rows = list(csv.DictReader(file))
    header = list(rows[0])
    assert header == [
        "timestamp",
        "decision_id",
        "robot_id",
        "arm",
        "phase",
        "condition",
        "R_c",
        "R_u",
        "rating",
        "expired",
        "propensity",
        "context.arm",
        "noise_db",
        "tags",
        "visitors",
    ]
    assert rows[0]["decision_id"] == first.id and rows[0]["R_u"] == "1.0"
    assert rows[0]["rating"] == "7.0" and rows[0]["context.arm"] == "left"
    assert rows[0]["visitors"] == "2" and rows[0]["noise_db"] == ""
    assert rows[1]["expired"] == "no_reward" and rows[1]["tags"] == '["kids"]'
    assert rows[2]["decision_id"] == third.id and rows[2]["expired"] == ""
    assert [row["phase"] for row in rows] == 6 * ["cold_start"] + 3 * ["bandit"]
    assert float(rows[0]["propensity"]) == first.propensity
    assert rows[0]["timestamp"] == first.timestamp.isoformat()
    table = interactions(path)
    assert table[1]["decision_id"] == second.id and table[1]["R_u"] is None
    assert table[1]["tags"] == ["kids"] and table[0]["visitors"] == 2
    assert export_csv(path, tmp_path / "again.csv") == 9
    assert (tmp_path / "again.csv").read_text() == (tmp_path / "table.csv").read_text()


def test_export_of_an_empty_store_has_the_header(path: Path, tmp_path: Path) -> None:
    """A store with no decisions exports a header line only."""
    Learner.open(path, thompson()).close()
    assert export_csv(path, tmp_path / "empty.csv") == 0
    assert (tmp_path / "empty.csv").read_text().splitlines()[0].startswith("timestamp,")


def test_cli_ledger_show(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`speechbandit ledger show PATH` prints counts, pending decisions and posteriors."""
    with Learner.open(path, thompson(), reward_timeout=3600) as learner:
        done = learner.decide()
        learner.reward(done.id, 1.0)
        waiting = learner.decide()
        assert main(["ledger", "show", str(path)]) == 0  # readable while the writer runs
    out = capsys.readouterr().out
    assert "decisions    2 (1 rewarded, 1 pending, 0 expired)" in out
    assert waiting.id in out and done.id not in out
    assert "reward timeout 3600s (no_reward)" in out
    assert f"{done.arm.name}   2      1     0.667" in out
    assert main(["ledger", "show", str(path.with_name("missing.db"))]) == 1
    assert "no store" in capsys.readouterr().err


def test_console_script_entry_point_runs() -> None:
    """`python -m speechbandit.cli ledger --help` lists the show command."""
    result = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "ledger", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "show" in result.stdout


def test_decision_is_frozen(path: Path) -> None:
    """A Decision cannot be changed after the fact."""
    with Learner.open(path, thompson()) as learner:
        decision = learner.decide()
    assert isinstance(decision, Decision)
    with pytest.raises(AttributeError):
        decision.propensity = 1.0  # type: ignore[misc]


def _events(path: Path) -> list[tuple[int, dict[str, Any]]]:
    from speechbandit.ledger import open_store

    store = open_store(path, readonly=True)
    try:
        return list(store.events())
    finally:
        store.close()


def test_public_names() -> None:
    """Learner and Decision are exported at the top level; every ledger name resolves."""
    import speechbandit
    import speechbandit.ledger

    assert {"Learner", "Decision"} <= set(speechbandit.__all__)
    assert speechbandit.Learner is speechbandit.ledger.Learner
    assert speechbandit.Decision is speechbandit.ledger.Decision
    for name in speechbandit.ledger.__all__:
        assert getattr(speechbandit.ledger, name) is not None
    assert speechbandit.ledger.__all__ == sorted(speechbandit.ledger.__all__)


def test_no_reward_closes_a_decision_as_missing_data(tmp_path: Path) -> None:
    """NO_REWARD on the learning signal closes the decision at once, with no update, durably."""
    from speechbandit import NO_REWARD, SPEECH_ARMS, ThompsonSampling
    from speechbandit.errors import InvalidStateError

    for suffix in (".db", ".jsonl"):
        path = tmp_path / f"walked{suffix}"
        with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
            walked, rated = learner.decide(), learner.decide()
            before = learner.posteriors()
            assert learner.reward(walked.id, NO_REWARD) is True
            assert learner.reward(walked.id, NO_REWARD) is False  # already closed
            assert learner.reward(walked.id, NO_REWARD, signal="R_c") is False
            assert learner.posteriors() == before
            assert [d.id for d in learner.pending()] == [rated.id]
            with pytest.raises(InvalidStateError):
                learner.reward(walked.id, 1.0)
            learner.reward(rated.id, 1.0)
            with pytest.raises(InvalidStateError):
                learner.reward(rated.id, NO_REWARD)
        with Learner.open(path) as again:
            assert again.pending() == [] and again.decision(walked.id).expired


def test_jsonl_errors_name_the_line(tmp_path: Path) -> None:
    """A reward whose decision line was deleted is an error naming the reward's line."""
    from speechbandit import SPEECH_ARMS, ThompsonSampling
    from speechbandit.ledger import CorruptStoreError

    path = tmp_path / "cut.jsonl"
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
        first = learner.decide()
        learner.reward(first.id, 1.0)
    lines = path.read_text().splitlines(keepends=True)
    kept = [line for line in lines if not ('"decision"' in line and first.id in line)]
    path.write_text("".join(kept))
    reward_line = next(i for i, line in enumerate(kept, 1) if '"reward"' in line)
    with pytest.raises(CorruptStoreError, match=rf"cut.jsonl:{reward_line}: record 3 follows"):
        Learner.open(path).close()


def test_opening_nothing_without_a_policy_leaves_no_files(tmp_path: Path) -> None:
    """Learner.open on a missing path without a policy raises and creates nothing."""
    for name in ("new.db", "new.jsonl"):
        with pytest.raises(InvalidArgumentError, match="pass policy="):
            Learner.open(tmp_path / name)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_learner_is_safe_to_share_between_threads(tmp_path: Path, suffix: str) -> None:
    """Two threads deciding and rewarding on one Learner lose nothing (the console's case)."""
    import threading

    from speechbandit import SPEECH_ARMS, ThompsonSampling

    path = tmp_path / f"shared{suffix}"
    learner = Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=4))
    ids: list[str] = []
    failures: list[BaseException] = []

    def work() -> None:
        try:
            for i in range(40):
                decision = learner.decide({"i": i})
                ids.append(decision.id)
                learner.reward(decision.id, float(i % 2))
        except BaseException as exc:  # reported below, in the test's thread
            failures.append(exc)

    threads = [threading.Thread(target=work) for _ in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    live = learner.posteriors()
    learner.close()
    assert failures == []
    with Learner.open(path) as again:
        assert sorted(again.decision_ids()) == sorted(ids) and len(set(ids)) == 80
        assert again.posteriors() == live and again.pending() == []
