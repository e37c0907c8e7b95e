"""Replay equals live: any interleaving of decisions, rewards, expiries and restarts."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any
from unittest import mock

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.errors import InvalidStateError
from speechbandit.ledger import replay

operations = st.lists(
    st.one_of(
        st.tuples(st.just("decide"), st.sampled_from([None, ["SC", "FD"], ["ND"]])),
        st.tuples(
            st.just("reward"),
            st.integers(0, 40),
            st.sampled_from(["R_u", "R_u", "R_c", "rating"]),
            st.sampled_from([0.0, 0.5, 1.0]),
        ),
        st.tuples(st.just("wait"), st.sampled_from([1.0, 30.0, 400.0])),
        st.tuples(st.just("reopen")),
    ),
    max_size=60,
)


def _policy(kind: str) -> Any:
    if kind == "cold":
        return ColdStart(ThompsonSampling(SPEECH_ARMS, seed=3), pulls_per_arm=1, seed=4)
    return ThompsonSampling(SPEECH_ARMS, forgetting=0.9, half_life=500.0, seed=3)


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
@settings(max_examples=50, deadline=None)
@given(
    steps=operations,
    kind=st.sampled_from(["cold", "forgetting"]),
    outcome=st.sampled_from(["no_reward", "failure"]),
    every=st.sampled_from([1, 3, 64]),
)
def test_reopened_learner_equals_the_live_one(
    suffix: str, steps: list[tuple[Any, ...]], kind: str, outcome: str, every: int
) -> None:
    """After every restart the policy (RNG included) and the joined rewards are as they were.

    ``every`` is how often a decision carries the policy's checkpoint: reopening
    replays the choices after the last one.
    """
    with (
        mock.patch("speechbandit.ledger.learner.CHECKPOINT_EVERY", every),
        tempfile.TemporaryDirectory() as folder,
    ):
        path = Path(folder) / f"run{suffix}"
        now = [1_700_000_000.0]
        options: dict[str, Any] = {"clock": lambda: now[0]}
        learner = Learner.open(
            path, _policy(kind), reward_timeout=600.0, timeout_outcome=outcome, **options
        )
        ids: list[str] = []
        stored: dict[tuple[str, str], float] = {}
        try:
            for step in steps:
                if step[0] == "decide":
                    ids.append(learner.decide(allowed=step[1]).id)
                elif step[0] == "reward" and ids:
                    did, signal, value = ids[step[1] % len(ids)], step[2], step[3]
                    learner.pending_ids()  # runs the timeout sweep, a change of its own
                    before = json.dumps(learner.policy.to_dict())
                    try:
                        fresh = learner.reward(did, value, signal=signal)
                    except InvalidStateError:
                        assert json.dumps(learner.policy.to_dict()) == before
                        assert stored.get((did, signal), value) != value or did in set(
                            learner.expired_ids()
                        )
                        continue
                    assert fresh == ((did, signal) not in stored)
                    stored[(did, signal)] = value
                elif step[0] == "wait":
                    now[0] += step[1]
                elif step[0] == "reopen":
                    pending = learner.pending_ids()  # sweeps first, as opening would
                    live = learner.policy.to_dict()
                    learner.close()
                    learner = Learner.open(path, **options)
                    assert learner.policy.to_dict() == live
                    assert learner.pending_ids() == pending
            assert learner.decision_ids() == ids
            for (did, signal), value in stored.items():
                assert learner.decision(did).rewards[signal].value == value
            live_posteriors = learner.posteriors()
        finally:
            learner.close()
        rebuilt = replay(path)
        assert {arm.name: rebuilt.posterior(arm) for arm in rebuilt.arms} == live_posteriors  # type: ignore[attr-defined]
