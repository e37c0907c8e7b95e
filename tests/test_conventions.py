"""docs/conventions.md, checked: every public mapping about arms is keyed the same way."""

from __future__ import annotations

from pathlib import Path

from speechbandit import (
    SPEECH_ARMS,
    ColdStart,
    Learner,
    StratifiedThompson,
    ThompsonSampling,
    Uniform,
)
from speechbandit.sim import paper_environment, simulate

NAMES = [arm.name for arm in SPEECH_ARMS]


def keyed_by_name(mapping: object) -> bool:
    return isinstance(mapping, dict) and list(mapping) == NAMES


def test_every_public_mapping_about_arms_is_keyed_by_arm_name(tmp_path: Path) -> None:
    """Policies, the learner, Decision and SimulationResult all key by the arm's name, in order."""
    thompson = ThompsonSampling(SPEECH_ARMS, seed=1)
    cold = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=1, seed=2)
    stratified = StratifiedThompson(SPEECH_ARMS, by=("crowd",), seed=3)
    for policy in (thompson, cold, Uniform(SPEECH_ARMS, seed=4), stratified):
        assert keyed_by_name(policy.propensities()), type(policy).__name__
    for bayesian in (thompson, cold):
        assert keyed_by_name(bayesian.posteriors())
    assert keyed_by_name(cold.remaining())
    with Learner.open(tmp_path / "ledger.db", ThompsonSampling(SPEECH_ARMS, seed=5)) as learner:
        decision = learner.decide()
        assert keyed_by_name(decision.propensities)
        assert keyed_by_name(decision.posteriors)
        assert keyed_by_name(learner.posteriors())
    result = simulate("thompson", paper_environment("R_u"), rounds=20, replications=3, seed=6)
    assert keyed_by_name(result.posteriors(0))
    assert keyed_by_name(result.chosen_rate)
    assert [row.arm for row in result.table()] == NAMES


def test_arm_objects_are_accepted_wherever_an_arm_is_passed_in() -> None:
    """update, allowed= and lookups take an Arm or its name alike."""
    by_arm, by_name = ThompsonSampling(SPEECH_ARMS, seed=7), ThompsonSampling(SPEECH_ARMS, seed=7)
    by_arm.update(SPEECH_ARMS[3], 1.0, timestamp=1.0)
    by_name.update("ND", 1.0, timestamp=1.0)
    assert by_arm.posteriors() == by_name.posteriors()
    assert by_arm.propensities(allowed=[SPEECH_ARMS[0], SPEECH_ARMS[3]]) == by_name.propensities(
        allowed=["SC", "ND"]
    )
    assert by_arm.posterior(SPEECH_ARMS[3]) == by_name.posterior("ND")
