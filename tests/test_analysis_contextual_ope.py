"""Off-policy evaluation of contextual policies from a uniform log (issue 13 item 6)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from speechbandit import NamedArm, ThompsonSampling
from speechbandit.analysis import (
    BestArmPerContext,
    InteractionTable,
    always_target,
    evaluate_factories,
    evaluate_policy,
    write_report,
)
from speechbandit.errors import InvalidArgumentError

# Planted: alone, SC wins; in a crowd, ND wins; FD is middling everywhere.
TRUTH = {
    ("no", "SC"): 0.8,
    ("no", "ND"): 0.2,
    ("no", "FD"): 0.5,
    ("yes", "SC"): 0.2,
    ("yes", "ND"): 0.8,
    ("yes", "FD"): 0.5,
}
ARMS = ["SC", "ND", "FD"]


def _uniform_rows(n: int, seed: int) -> list[dict[str, object]]:
    rng = np.random.default_rng(seed)
    rows: list[dict[str, object]] = []
    for _ in range(n):
        crowd, arm = str(rng.choice(["no", "yes"])), str(rng.choice(ARMS))
        rows.append(
            {
                "arm": arm,
                "phase": "uniform",
                "condition": "uniform",
                "R_u": int(rng.random() < TRUTH[(crowd, arm)]),
                "crowd": crowd,
                "propensity": 1 / 3,
            }
        )
    return rows


class Fixed:
    """A test policy that always plays one arm (a context-blind factory target)."""

    def __init__(self, arm: str) -> None:
        self.arm = arm

    def select(self, context: Any = None, *, allowed: Any = None) -> Any:
        return NamedArm(self.arm)

    def update(
        self, arm: Any, reward: float, *, context: Any = None, timestamp: Any = None
    ) -> None:
        pass

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        return {a: float(a == self.arm) for a in ARMS}


class ContextualOracle(Fixed):
    """A contextual test policy: SC alone, ND in a crowd (the planted best arm per context)."""

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        best = "ND" if (context or {}).get("crowd") == "yes" else "SC"
        return {a: float(a == best) for a in ARMS}


def test_values_of_context_free_and_contextual_policies() -> None:
    """The per-context policies are worth ~0.8, context-free ones ~0.5; intervals cover truth."""
    table = InteractionTable.from_rows(_uniform_rows(3000, seed=1))
    arms = [NamedArm(a) for a in ARMS]
    values = {
        v.target: v
        for v in evaluate_factories(
            table,
            {
                "thompson": lambda: ThompsonSampling(arms, seed=3),
                "per context": lambda: BestArmPerContext(arms),
                "fixed": lambda: BestArmPerContext(arms, by=()),
                "oracle": lambda: ContextualOracle("SC"),
            },
            signal="R_u",
            n_bootstrap=300,
            seed=4,
        )
    }
    for name in ("per context", "oracle"):
        for estimate in (values[name].ips, values[name].snips, values[name].dr):
            assert estimate.lower <= 0.8 <= estimate.upper, (name, estimate)
    # Context-free: the best single arm is worth 0.5 (every arm averages 0.5 over contexts).
    for name in ("thompson", "fixed"):
        assert abs(values[name].snips.value - 0.5) < 0.05, name
    assert values["per context"].snips.lower > values["thompson"].snips.upper
    assert values["oracle"].effective_sample_size == pytest.approx(1000, rel=0.1)


def test_a_fixed_policy_factory_equals_the_fixed_target() -> None:
    """A factory of a policy that always plays ND gives evaluate_policy's always-ND estimate."""
    table = InteractionTable.from_rows(_uniform_rows(600, seed=5))
    (value,) = evaluate_factories(table, {"nd": lambda: Fixed("ND")}, signal="R_u", seed=6)
    fixed = evaluate_policy(table, always_target("ND"), signal="R_u", seed=6)
    assert value.ips.value == pytest.approx(fixed.ips.value, abs=1e-12)
    assert value.snips.value == pytest.approx(fixed.snips.value, abs=1e-12)


def test_bad_factories_are_errors() -> None:
    """Factories must make policies over the log's arms with probabilities that sum to 1."""
    table = InteractionTable.from_rows(_uniform_rows(50, seed=7))

    class Elsewhere(Fixed):
        def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
            return {"XX": 1.0}

    class Broken(Fixed):
        def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
            return {"SC": 0.7}

    with pytest.raises(InvalidArgumentError, match="never tried"):
        evaluate_factories(table, {"x": lambda: Elsewhere("SC")}, signal="R_u")
    with pytest.raises(InvalidArgumentError, match="not probabilities"):
        evaluate_factories(table, {"x": lambda: Broken("SC")}, signal="R_u")
    with pytest.raises(InvalidArgumentError, match="lacks select"):
        evaluate_factories(table, {"x": lambda: object()}, signal="R_u")  # type: ignore[dict-item]
    with pytest.raises(InvalidArgumentError, match="folds"):
        evaluate_factories(table, {"x": lambda: Fixed("SC")}, signal="R_u", folds=1)
    with pytest.raises(InvalidArgumentError, match="no context column"):
        evaluate_factories(table, {"x": lambda: Fixed("SC")}, signal="R_u", context=["mood"])


def test_the_report_has_the_contextual_section(tmp_path: Path) -> None:
    """A uniform log with context: the report estimates each policy's value with intervals."""
    table = InteractionTable.from_rows(_uniform_rows(300, seed=8))
    write_report(table, tmp_path, n_bootstrap=30, format="svg")
    markdown = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "## Off-policy evaluation of contextual policies" in markdown
    for name in ("Thompson sampling (context-free)", "best fixed arm per context"):
        assert f"| uniform | R_u | {name} |" in markdown
    # It says what it measures: the frozen policy, and the one deployed from the first visitor.
    assert "**Frozen after learning**" in markdown and "IPS (frozen)" in markdown
    assert "**Deployed from the first visitor**" in markdown
    row = next(line for line in markdown.splitlines() if "| uniform | R_u | Thompson" in line)
    assert ", T = " in row.split("|")[-2]


def test_the_contextual_helpers_policies_are_valued_where_installed() -> None:
    """LogisticThompson and StratifiedThompson (issue 13) through the same factory interface."""
    import speechbandit

    if not hasattr(speechbandit, "LogisticThompson"):
        pytest.skip("the contextual policies are not on this branch yet")
    spec = speechbandit.PAPER_CONTEXT
    arms = [a for a in speechbandit.SPEECH_ARMS if a.name in ARMS]
    table = InteractionTable.from_rows(_uniform_rows(1500, seed=9))
    values = evaluate_factories(
        table,
        {
            "logistic": lambda: speechbandit.LogisticThompson(arms, spec, seed=1),
            "stratified": lambda: speechbandit.StratifiedThompson(
                arms, ["crowd"], spec=spec, seed=1
            ),
        },
        signal="R_u",
        n_bootstrap=200,
        seed=2,
    )
    for value in values:
        assert value.snips.value > 0.7, value  # they learn the planted context effect
