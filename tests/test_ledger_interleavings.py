"""Any interleaving of decide, reward, timeout and restore leaves a ledger that resumes exactly.

Driven by the kit's ``ledger_steps`` strategy (speechbandit.testing.strategies).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hypothesis import given, settings

from speechbandit import SPEECH_ARMS, InvalidArgumentError, Learner, ThompsonSampling
from speechbandit.testing import strategies as sbst


class Clock:
    def __init__(self) -> None:
        self.now = 1_700_000_000.0

    def __call__(self) -> float:
        return self.now


def snapshot(learner: Learner) -> tuple[Any, ...]:
    return (
        learner.posteriors(),
        learner.decision_ids(),
        learner.pending_ids(),
        learner.expired_ids(),
        learner.policy.to_dict(),
    )


@settings(max_examples=30)
@given(steps=sbst.ledger_steps(SPEECH_ARMS, signals=("R_u", "R_c")))
def test_any_interleaving_resumes_exactly(tmp_path_factory: Any, steps: list[Any]) -> None:
    path: Path = tmp_path_factory.mktemp("ledger") / "robot.db"
    clock = Clock()
    options = {"reward_timeout": 600.0, "clock": clock}
    learner = Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=3), **options)
    try:
        ids: list[str] = []
        for step in steps:
            if isinstance(step, sbst.Decide):
                decision = learner.decide(allowed=step.allowed)
                assert step.allowed is None or decision.arm.name in step.allowed
                ids.append(decision.id)
            elif isinstance(step, sbst.RewardStep) and ids:
                target = ids[step.decision % len(ids)]
                before = snapshot(learner)
                try:
                    learner.reward(target, step.value, signal=step.signal)
                except InvalidArgumentError:
                    assert snapshot(learner) == before  # a refused reward changes nothing
            elif isinstance(step, sbst.Timeout):
                clock.now += step.seconds
            elif isinstance(step, sbst.Restore):
                before = snapshot(learner)
                learner.close()
                learner = Learner.open(path, **options)
                assert snapshot(learner) == before
    finally:
        learner.close()
