"""Contexts go back to the policy: on a reward, a timeout counted as failure, replay and resume.

A small contextual policy of the test's own (one Beta posterior per crowd level
and arm, Thompson sampling within the level) learns only if the learner hands
each reward its decision's stored context; a learner killed and reopened at
every step must then choose exactly as one that ran straight through.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, Learner
from speechbandit.arms import Arm, arm_from_dict, arm_to_dict
from speechbandit.ledger import replay
from speechbandit.policies import register_policy
from speechbandit.propensity import thompson_propensities


class PerCrowd:
    """Thompson sampling with one Beta(1, 1) per (``context["crowd"]``, arm): a test double."""

    name = "per-crowd"
    kind = "per-crowd"

    def __init__(self, arms: Iterable[Arm], *, seed: int = 0) -> None:
        self._arms = tuple(arms)
        self.counts: dict[str, list[list[float]]] = {}
        self._rng = np.random.default_rng(seed)

    @property
    def arms(self) -> tuple[Arm, ...]:
        return self._arms

    def _level(self, context: Mapping[str, Any] | None) -> list[list[float]]:
        level = str((context or {}).get("crowd", "none"))
        return self.counts.setdefault(level, [[1.0, 1.0] for _ in self._arms])

    def _allowed(self, allowed: Iterable[Arm | str] | None) -> list[int]:
        names = None if allowed is None else {getattr(a, "name", a) for a in allowed}
        return [i for i, arm in enumerate(self._arms) if names is None or arm.name in names]

    def select(
        self,
        context: Mapping[str, Any] | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
    ) -> Arm:
        pairs = self._level(context)
        draws = {i: self._rng.beta(*pairs[i]) for i in self._allowed(allowed)}
        return self._arms[max(draws, key=draws.__getitem__)]

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Mapping[str, Any] | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        name = getattr(arm, "name", arm)
        index = next(i for i, a in enumerate(self._arms) if a.name == name)
        pair = self._level(context)[index]
        pair[0] += reward
        pair[1] += 1.0 - reward

    def propensities(
        self,
        context: Mapping[str, Any] | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
    ) -> dict[str, float]:
        pairs = self._level(context)
        chosen = self._allowed(allowed)
        shares = thompson_propensities(
            np.array([pairs[i][0] for i in chosen]), np.array([pairs[i][1] for i in chosen])
        )
        result = {arm.name: 0.0 for arm in self._arms}
        for i, share in zip(chosen, shares, strict=True):
            result[self._arms[i].name] = float(share)
        return result

    def config(self) -> dict[str, Any]:
        return {"arms": [arm_to_dict(arm) for arm in self._arms]}

    def to_dict(self) -> dict[str, Any]:
        state = self._rng.bit_generator.state
        return {"policy": self.name, "config": self.config(), "counts": self.counts, "rng": state}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PerCrowd:
        policy = cls(arm_from_dict(arm) for arm in data["config"]["arms"])
        policy.counts = {k: [list(p) for p in v] for k, v in data["counts"].items()}
        policy._rng.bit_generator.state = data["rng"]
        return policy

    def add_arm(self, arm: Arm) -> None:
        self._arms += (arm,)
        for pairs in self.counts.values():
            pairs.append([1.0, 1.0])

    def remove_arm(self, arm: Arm | str) -> None:
        raise NotImplementedError("not needed here")


# The store's checkpoints name PerCrowd's kind: the registry finds it (as a user's would).
register_policy(PerCrowd)


def _visitors(count: int) -> list[tuple[str, float]]:
    """(crowd level, reward) per visitor: crowds reward FC, single visitors ND."""
    rng = np.random.default_rng(42)
    return [(str(rng.choice(["yes", "no"])), float(rng.random() < 0.6)) for _ in range(count)]


def _run(path: Path, reopen: bool, timeout_failures: bool) -> tuple[list[str], dict[str, Any]]:
    """Decide for 40 visitors, reward each one decision late; reopen between steps if asked."""
    now = [1_700_000_000.0]
    options: dict[str, Any] = {"clock": lambda: now[0]}
    learner = Learner.open(
        path,
        PerCrowd(SPEECH_ARMS, seed=7),
        reward_timeout=100.0,
        timeout_outcome="failure",
        **options,
    )
    chosen, waiting = [], []
    try:
        for number, (crowd, value) in enumerate(_visitors(40)):
            now[0] += 10.0
            decision = learner.decide({"crowd": crowd, "visitor": number})
            chosen.append(decision.arm.name)
            waiting.append((decision.id, value))
            if reopen:
                learner.close()
                learner = Learner.open(path, **options)
            if len(waiting) > 1 and not (timeout_failures and number % 5 == 0):
                did, late = waiting.pop(0)
                learner.reward(did, late)
            elif timeout_failures and number % 5 == 0:
                waiting.pop(0)  # never rewarded: closed as a failure after 100 s
        now[0] += 500.0
        learner.pending_ids()
        return chosen, learner.policy.to_dict()
    finally:
        learner.close()


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
@pytest.mark.parametrize("timeout_failures", [False, True], ids=["rewards", "timeouts"])
def test_a_contextual_learner_resumes_exactly(
    tmp_path: Path, suffix: str, timeout_failures: bool
) -> None:
    """Reopened at every step, the contextual learner chooses and learns as one run would."""
    straight = _run(tmp_path / f"straight{suffix}", False, timeout_failures)
    resumed = _run(tmp_path / f"resumed{suffix}", True, timeout_failures)
    assert resumed == straight
    counts = straight[1]["counts"]
    assert set(counts) == {"yes", "no"}  # both crowd levels learnt: contexts reached update
    learnt = sum(a + b - 2.0 for pairs in counts.values() for a, b in pairs)
    failures = sum(b - 1.0 for pairs in counts.values() for _, b in pairs)
    assert learnt == 40 and failures > 0
    rebuilt = replay(tmp_path / f"resumed{suffix}")
    assert rebuilt.to_dict()["counts"] == counts  # type: ignore[attr-defined]


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_each_reward_reaches_the_context_of_its_decision(tmp_path: Path, suffix: str) -> None:
    """A reward given after a decision in another context updates the first one's level."""
    with Learner.open(tmp_path / f"s{suffix}", PerCrowd(SPEECH_ARMS[:2])) as learner:
        crowd = learner.decide({"crowd": "yes"})
        alone = learner.decide({"crowd": "no"})
        learner.reward(crowd.id, 1.0)
        learner.reward(alone.id, 0.0)
        counts = learner.policy.to_dict()["counts"]
    arms = [arm.name for arm in SPEECH_ARMS[:2]]
    assert counts["yes"][arms.index(crowd.arm.name)] == [2.0, 1.0]
    assert counts["no"][arms.index(alone.arm.name)] == [1.0, 2.0]
    with Learner.open(tmp_path / f"s{suffix}") as again:
        assert again.policy.to_dict()["counts"] == counts
