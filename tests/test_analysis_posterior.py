"""Posterior summaries: exact P(best) and regret against Monte Carlo, input validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit.analysis import (
    InteractionTable,
    expected_maximum,
    posterior_summary,
    summarize_counts,
)

from .analysis_logs import paper_rows

COUNTS = {"SC": (44, 18), "SD": (39, 19), "NC": (98, 62), "ND": (240, 146), "FC": (16, 6)}


def test_summary_matches_monte_carlo() -> None:
    """Means, intervals, P(best) and the leader's regret agree with seeded Monte Carlo."""
    summary = summarize_counts(COUNTS)
    rng = np.random.default_rng(0)
    draws = np.column_stack([rng.beta(1 + s, 1 + n - s, size=400_000) for n, s in COUNTS.values()])
    best = np.bincount(draws.argmax(axis=1), minlength=len(COUNTS)) / draws.shape[0]
    for i, arm in enumerate(summary.arms):
        n, s = COUNTS[arm.arm]
        assert arm.mean == pytest.approx((1 + s) / (2 + n))
        assert arm.lower == pytest.approx(np.quantile(draws[:, i], 0.025), abs=2e-3)
        assert arm.upper == pytest.approx(np.quantile(draws[:, i], 0.975), abs=2e-3)
        assert arm.prob_best == pytest.approx(best[i], abs=5e-3)
    leader = list(COUNTS).index(summary.leader)
    regret = float(np.mean(draws.max(axis=1) - draws[:, leader]))
    assert summary.leader == "NC"
    assert summary.expected_regret == pytest.approx(regret, abs=5e-4)


@settings(max_examples=40)
@given(st.lists(st.tuples(st.floats(0.2, 300), st.floats(0.2, 300)), min_size=1, max_size=6))
def test_expected_maximum_bounds(params: list[tuple[float, float]]) -> None:
    """E[max] lies between the largest mean and 1, and equals the mean for one arm."""
    alpha, beta = (np.array(v) for v in zip(*params, strict=True))
    value = expected_maximum(alpha, beta)
    means = alpha / (alpha + beta)
    assert means.max() - 1e-9 <= value <= 1 + 1e-12
    if len(params) == 1:
        assert value == pytest.approx(means[0], abs=1e-9)


def test_half_and_all_of_a_condition() -> None:
    """fraction=0.5 uses the first half of a condition's rows, fraction=1 all of them."""
    table = InteractionTable.from_rows(paper_rows())
    full = posterior_summary(table, "R_u").by_arm()
    assert (full["ND"].n, full["ND"].successes) == (240, 146)
    half = posterior_summary(table, "R_u", fraction=0.5)
    assert sum(a.n for a in half.arms) == 240
    uniform = posterior_summary(table, "uniform", signal="R_t").by_arm()
    assert (uniform["FD"].n, uniform["FD"].successes) == (74, 56)


def test_invalid_input() -> None:
    """Bad counts, priors, levels, fractions and conditions raise ValueError."""
    with pytest.raises(ValueError, match="at least one arm"):
        summarize_counts({})
    with pytest.raises(ValueError, match="successes"):
        summarize_counts({"SC": (3, 4)})
    with pytest.raises(ValueError, match="prior"):
        summarize_counts({"SC": (3, 1)}, prior=(0.0, 1.0))
    with pytest.raises(ValueError, match="level"):
        summarize_counts({"SC": (3, 1)}, level=1.0)
    with pytest.raises(ValueError, match="finite"):
        expected_maximum([np.nan], [1.0])
    table = InteractionTable.from_rows(paper_rows())
    with pytest.raises(ValueError, match="fraction"):
        posterior_summary(table, "R_u", fraction=0.0)
    with pytest.raises(ValueError, match="no rows of condition"):
        posterior_summary(table, "R_x")
    with pytest.raises(ValueError, match="needs a reward signal"):
        posterior_summary(table, "uniform")
