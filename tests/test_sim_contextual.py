"""The vectorised contextual runner: agrees with the one-at-a-time policies, reports per context."""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pytest

from speechbandit import Arm, InvalidArgumentError, LinUCB, LogisticThompson, StratifiedThompson
from speechbandit.cli import main
from speechbandit.context import PAPER_CONTEXT, ContextSpec
from speechbandit.sim import (
    CONTEXTUAL_POLICY_NAMES,
    ContextualEnvironment,
    ContextualSimulationResult,
    paper_contextual_environment,
    paper_environment,
    simulate,
    spec_from_environment,
)

PAPER = paper_contextual_environment("R_u")
#: Strong planted arm x context effects: each group of visitors has its own best arm.
PLANTED = ContextualEnvironment(
    {"SC": 0.0, "ND": 0.0, "FC": 1.0},
    {"ND:group=single": 1.5, "FC:group=single": -1.5, "SC:motivation=education": 3.0},
    mix={
        "group": {"group": 0.5, "single": 0.5},
        "motivation": {"function": 0.7, "education": 0.3},
    },
)


def _logistic(arms: Sequence[Arm], seed: int) -> Any:
    return LogisticThompson(arms, PAPER_CONTEXT, seed=seed)


def _stratified(arms: Sequence[Arm], seed: int) -> Any:
    return StratifiedThompson(arms, seed=seed)


def _linucb(arms: Sequence[Arm], seed: int) -> Any:
    return LinUCB(arms, PAPER_CONTEXT, seed=seed)


@pytest.mark.parametrize(
    ("name", "factory"),
    [("logistic-thompson", _logistic), ("stratified-thompson", _stratified), ("linucb", _linucb)],
)
def test_vectorised_agrees_with_one_decision_at_a_time(name: str, factory: Any) -> None:
    """Same regret and arm shares in distribution (seeded; margins of 5 standard errors)."""
    fast = simulate(name, PAPER, rounds=120, replications=200, seed=11)
    slow = simulate(factory, PAPER, rounds=120, replications=80, seed=12)
    assert fast.chosen.shape[1] == slow.chosen.shape[1] == 150
    a, b = fast.regret.sum(axis=1), slow.regret.sum(axis=1)
    error = math.sqrt(a.var() / a.size + b.var() / b.size)
    assert abs(a.mean() - b.mean()) < 5 * error + 0.5
    for arm, share in fast.chosen_rate.items():
        assert abs(share - slow.chosen_rate[arm]) < 0.05, arm
    # The optimal-arm shares agree too.
    optimal_slow = (slow.regret < 1e-12).mean()
    assert abs(fast.share_best - optimal_slow) < 0.05


def test_the_result_reports_regret_best_arm_share_and_the_learnt_policy() -> None:
    result = simulate("logistic-thompson", PLANTED, rounds=1500, replications=30, seed=3)
    assert isinstance(result, ContextualSimulationResult)
    assert np.array_equal(result.optimal, result.regret < 1e-12)
    rows = result.learnt_policy()
    assert len(rows) == 4 and math.isclose(sum(r["share"] for r in rows), 1.0)
    by_context = {(r["context"]["group"], r["context"]["motivation"]): r for r in rows}
    assert by_context[("single", "function")]["best_arm"] == "ND"
    assert by_context[("group", "function")]["best_arm"] == "FC"
    assert by_context[("group", "education")]["best_arm"] == "SC"
    for row in rows:
        assert math.isclose(sum(row["learnt"].values()), 1.0)
        assert row["learnt_arm"] == row["best_arm"] and row["agreement"] >= 0.7
    late = result.optimal[:, -500:].mean()
    assert late > 0.85 > result.optimal[:, :100].mean()
    summary = json.loads(json.dumps(result.summary()))
    assert summary["share_best_arm"] == result.share_best
    assert summary["learnt_policy"][0]["context"] == {"group": "group", "motivation": "function"}


@pytest.mark.parametrize("name", CONTEXTUAL_POLICY_NAMES)
def test_every_contextual_policy_beats_context_free_thompson_sampling_on_planted_effects(
    name: str,
) -> None:
    contextual = simulate(name, PLANTED, rounds=2000, replications=20, seed=5)
    plain = simulate("thompson", PLANTED, rounds=2000, replications=20, seed=5)
    assert contextual.mean_regret < 0.7 * plain.mean_regret


def test_seeds_delay_missing_and_options() -> None:
    first = simulate("stratified-thompson", PAPER, rounds=50, replications=10, seed=1)
    again = simulate("stratified-thompson", PAPER, rounds=50, replications=10, seed=1)
    assert np.array_equal(first.chosen, again.chosen)
    late = simulate(
        "logistic-thompson", PAPER, rounds=50, replications=10, seed=1, delay=3, missing=0.3
    )
    assert late.observed.mean() < 0.85
    options = simulate(
        "logistic-thompson",
        PAPER,
        rounds=20,
        replications=5,
        seed=1,
        covariance="full",
        forgetting=0.95,
        exploration=1.0,
    )
    assert options.options["covariance"] == "full"
    narrow = simulate(
        "stratified-thompson", PAPER, rounds=20, replications=5, seed=1, by=("group",)
    )
    assert narrow.regret.shape == (5, 50)
    small = simulate(
        "linucb", PAPER, rounds=20, replications=5, seed=1,
        spec=ContextSpec({"group": ("group", "single")}),
    )  # fmt: skip
    assert small.regret.shape == (5, 50)


def test_the_spec_comes_from_the_environment() -> None:
    assert spec_from_environment(PAPER) == PAPER_CONTEXT
    assert spec_from_environment(PLANTED).names == ("group", "motivation")


@pytest.mark.parametrize(
    ("environment", "options"),
    [
        (paper_environment("R_u"), {}),  # no contexts
        (PAPER, {"nonsense": 1}),
        (PAPER, {"spec": "crowd"}),
        (PAPER, {"prior_precision": -1}),
    ],
)
def test_bad_calls_are_refused(environment: Any, options: dict[str, Any]) -> None:
    with pytest.raises(InvalidArgumentError):
        simulate("logistic-thompson", environment, rounds=5, replications=2, **options)


def test_stratifying_by_a_variable_the_environment_lacks_is_refused() -> None:
    with pytest.raises(InvalidArgumentError, match="crowd"):
        simulate(
            "stratified-thompson",
            PLANTED,
            rounds=5,
            replications=2,
            spec=PAPER_CONTEXT,
            by=("crowd",),
        )


def test_workers_give_the_same_result() -> None:
    one = simulate("linucb", PAPER, rounds=40, replications=20, chunk_size=10, seed=4)
    two = simulate("linucb", PAPER, rounds=40, replications=20, chunk_size=10, seed=4, workers=2)
    assert np.array_equal(one.chosen, two.chosen)


def test_the_command_line_runs_the_paper_context() -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(
            ["simulate", "--environment", "paper-context", "--reward", "R_u",
             "--policy", "logistic-thompson", "--replications", "10", "--rounds", "40",
             "--seed", "1", "--json"]
        )  # fmt: skip
    summary = json.loads(out.getvalue())
    assert status == 0 and summary["policy"] == "logistic-thompson"
    assert len(summary["learnt_policy"]) == 32
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        main(["simulate", "--environment", "paper-context", "--policy", "linucb",
              "--replications", "5", "--rounds", "10", "--seed", "1"])  # fmt: skip
    assert "got their best arm" in text.getvalue()
    assert "crowd=yes group=single ask_direction=no motivation=education" in text.getvalue()
    errors = io.StringIO()
    with contextlib.redirect_stderr(errors):
        status = main(["simulate", "--policy", "linucb", "--replications", "5"])
    assert status != 0 and "paper-context" in errors.getvalue()
