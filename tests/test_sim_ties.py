"""The vectorized Thompson draw at the edges: logit-scale draws, exact ties broken at random.

Under forgetting a Beta parameter can fall far below 1; float64 Beta draws are then
exactly 1.0 and ``argmax`` would always pick the first such arm. The runner draws on
the logit scale instead; these tests compare its choice frequencies with the exact
propensities, and the whole run with the one-at-a-time policy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import Arm, NamedArm, ThompsonSampling
from speechbandit.propensity import thompson_propensities
from speechbandit.sim import BernoulliEnvironment, paper_environment, simulate
from speechbandit.sim.runner import _Thompson

DRAWS = 100_000


def _frequencies(alpha: Sequence[float], beta: Sequence[float], seed: int) -> np.ndarray:
    """How often the vectorized draw picks each arm over DRAWS rows in the same state."""
    k = len(alpha)
    options = {"alpha0": list(alpha), "beta0": list(beta), "forgetting": 0.5, "discount": "played"}
    state = _Thompson(DRAWS, k, np.random.default_rng(seed), options, total=1)
    assert not state.plain  # forgetting < 1: the logit-scale draw
    chosen = state.choose(0, DRAWS, np.empty(DRAWS, dtype=np.intp))
    return np.bincount(chosen, minlength=k) / DRAWS


def _assert_matches(frequencies: np.ndarray, exact: np.ndarray) -> None:
    standard_error = np.sqrt(np.maximum(exact * (1 - exact), 1e-12) / DRAWS)
    assert np.all(np.abs(frequencies - exact) <= 5 * standard_error + 1e-9), (frequencies, exact)


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [
        ([10.0, 10.0], [0.01, 0.02]),  # both draws next to 1; the case
        ([9.9, 9.9, 3.0], [0.015, 0.015, 0.6]),  # two equal arms at the edge: 50/50 between them
        ([1e-3, 5.0], [1.0, 5.0]),  # draws next to 0
        ([1e6, 1e6 - 2000.0], [1.0, 1.0]),
        ([2.0, 1.0, 0.5], [1.0, 2.0, 0.5]),
    ],
)
def test_choice_frequencies_match_exact_propensities_at_the_edges(
    alpha: list[float], beta: list[float]
) -> None:
    """Over 10^5 draws each arm is chosen at its exact propensity, within 5 standard errors."""
    _assert_matches(_frequencies(alpha, beta, seed=7), thompson_propensities(alpha, beta))


def test_tiny_beta_parameters_race_like_exponentials() -> None:
    """With beta parameters of 1e-5 to 1e-4 the draws lie within exp(-1/b) of 1.

    Then ``log(1 - theta_i)`` is ``-E_i / b_i`` up to O(1) (E_i exponential), so the
    arm chosen is the largest of exponentials of rates ``b_i``, whose propensities have
    a closed form: an independent reference where the quadrature is out of its range.
    """
    b = np.array([1e-5, 3e-5, 1e-4])
    frequencies = _frequencies([0.05, 0.5, 5.0], b.tolist(), seed=11)
    exact = np.empty(3)
    for i in range(3):
        others = np.delete(b, i)
        # P(X_i > X_j for all j) for X ~ Exp(rate b): inclusion-exclusion over the others.
        exact[i] = (
            1 - b[i] / (b[i] + others[0]) - b[i] / (b[i] + others[1]) + b[i] / (b[i] + others.sum())
        )
    _assert_matches(frequencies, exact)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        # log10 of alpha and beta, where the quadrature reference is exact (0.05 to 5000)
        st.tuples(st.floats(-1.3, 3.7), st.floats(-1.3, 3.7)),
        min_size=2,
        max_size=4,
    ),
    st.integers(0, 2**32 - 1),
)
def test_choice_frequencies_match_propensities_for_any_state(
    logs: list[tuple[float, float]], seed: int
) -> None:
    """For any state in the quadrature's range the frequencies follow the propensities."""
    alpha = [10.0**a for a, _ in logs]
    beta = [10.0**b for _, b in logs]
    _assert_matches(_frequencies(alpha, beta, seed=seed), thompson_propensities(alpha, beta))


def test_exact_ties_are_broken_uniformly_at_random() -> None:
    """Arms whose logit draws are all infinite (shapes near the float minimum) split evenly."""
    tiny = 1e-307
    frequencies = _frequencies([3.0, 3.0, 3.0], [tiny, tiny, tiny], seed=3)
    _assert_matches(frequencies, np.full(3, 1 / 3))


def test_a_run_under_forgetting_follows_its_own_propensities() -> None:
    """The issue's case in a whole run: two arms that always pay, forgetting 0.9.

    With ``delay=1`` the last reward never arrives, so the final posteriors are the
    state of the last decision: its choices must follow that state's propensities
    (the first-of-tied-draws argmax chose arm A about 68% of the time).
    """
    env = BernoulliEnvironment({"A": 1.0, "B": 1.0})
    result = simulate(
        "thompson",
        env,
        rounds=80,
        pulls_per_arm=5,
        replications=4000,
        seed=1,
        forgetting=0.9,
        delay=1,
    )
    assert result.alpha is not None and result.beta is not None
    assert np.median(result.beta) < 0.05  # the edge the issue describes
    p_a = np.array(
        [thompson_propensities(a, b)[0] for a, b in zip(result.alpha, result.beta, strict=True)]
    )
    chose_a = float((result.chosen[:, -1] == 0).sum())
    assert abs(chose_a - p_a.sum()) < 5 * math.sqrt(float((p_a * (1 - p_a)).sum())) + 1


def forgetful_factory(arms: Sequence[Arm], seed: int) -> ThompsonSampling:
    return ThompsonSampling(arms, forgetting=0.9, seed=seed)


def test_the_logit_draw_agrees_with_the_one_at_a_time_policy() -> None:
    """Under forgetting (the logit-scale path) the vectorized run and ThompsonSampling agree.

    The most-played arm's distribution (chi-square, alpha = 0.001) and mean regret.
    """
    from scipy import stats

    env = paper_environment("R_u")
    options = {"rounds": 100, "pulls_per_arm": 2, "seed": 99}
    vectorized = simulate("thompson", env, replications=2000, forgetting=0.9, **options)
    reference = simulate(forgetful_factory, env, replications=600, **options)
    table = np.array(
        [
            np.bincount(vectorized.counts.argmax(axis=1), minlength=6),
            np.bincount(reference.counts.argmax(axis=1), minlength=6),
        ]
    )
    table = table[:, table.sum(axis=0) > 0]
    assert stats.chi2_contingency(table).pvalue > 0.001
    v, r = vectorized.regret.sum(axis=1), reference.regret.sum(axis=1)
    standard_error = math.hypot(v.std() / math.sqrt(v.size), r.std() / math.sqrt(r.size))
    assert abs(v.mean() - r.mean()) < 4 * standard_error + 0.05 * r.mean()


def test_a_plain_run_keeps_numpys_beta_draw() -> None:
    """Priors >= 1 without forgetting take Generator.beta; the logit draw is only for the edges."""
    arms = [NamedArm("a"), NamedArm("b")]
    plain = {"alpha0": [1.0, 1.0], "beta0": [1.0, 1.0], "forgetting": 1.0, "discount": "played"}
    assert _Thompson(4, len(arms), np.random.default_rng(0), plain, total=480).plain
    low_prior = {**plain, "alpha0": [0.5, 1.0]}
    assert not _Thompson(4, 2, np.random.default_rng(0), low_prior, total=480).plain
    assert not _Thompson(4, 2, np.random.default_rng(0), plain, total=10**7).plain
