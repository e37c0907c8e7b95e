"""Tests for the exact Thompson-sampling propensities."""

from __future__ import annotations

import math
import warnings

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import integrate, special

from speechbandit import propensity
from speechbandit.propensity import thompson_propensities

FloatArray = npt.NDArray[np.float64]

FIELD_ALPHA = [19.0, 20.0, 63.0, 147.0, 7.0, 25.0]
FIELD_BETA = [27.0, 21.0, 37.0, 95.0, 11.0, 20.0]


# --------------------------------------------------------------------------- reference


def _cdf_logit(a: float, b: float, s: float) -> float:
    """Beta(a, b) CDF at x = expit(s), complemented above 1/2 for precision near 1."""
    if s <= 0.0:
        return float(special.betainc(a, b, special.expit(s)))
    return 1.0 - float(special.betainc(b, a, special.expit(-s)))


def reference_propensities(alpha: list[float], beta: list[float]) -> FloatArray:
    """Independent high-accuracy reference: adaptive QUADPACK per arm in logit space.

    The integrand f_a(s) * prod_{b != a} F_b(s) is integrated over the range where
    the maximum can lie (1e-14 tail quantiles, from ``betaincinv``), split at every
    arm's mode and at +-1, 3, 6 standard deviations; CDFs come straight from
    ``betainc`` at every abscissa (no shared grid, no cumulative quadrature).
    """
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    k = a.size
    if k == 1:
        return np.ones(1)
    q = np.maximum(special.betaincinv(np.r_[a, b], np.r_[b, a], 1e-14), 1e-305)
    q_logit = np.log(q) - np.log1p(-q)
    lo, hi = q_logit[:k], -q_logit[k:]
    s_lo, s_hi = float(lo.max()), float(hi.max())
    mode = np.log(a / b)
    sd = np.sqrt(1.0 / a + 1.0 / b)
    offsets = np.array([-6.0, -3.0, -1.0, 0.0, 1.0, 3.0, 6.0])
    points = np.concatenate([(mode[:, None] + sd[:, None] * offsets).ravel(), lo, hi])
    points = np.unique(np.clip(points, s_lo, s_hi))
    keep = np.r_[True, np.diff(points) > 1e-7 * (1.0 + np.abs(points[1:]))]
    keep[-1] = True
    points = np.r_[points[:-1][keep[:-1]], points[-1]]
    log_norm = special.betaln(a, b)
    out = np.zeros(k)
    for i in range(k):
        others = [j for j in range(k) if j != i]

        def integrand(s: float, i: int = i, others: list[int] = others) -> float:
            log_x = -np.logaddexp(0.0, -s)
            log_1mx = -np.logaddexp(0.0, s)
            value = math.exp(a[i] * log_x + b[i] * log_1mx - log_norm[i])
            for j in others:
                value *= _cdf_logit(a[j], b[j], s)
            return value

        total = 0.0
        for left, right in zip(points[:-1], points[1:], strict=True):
            with warnings.catch_warnings():
                # Roundoff warnings at 1e-14 requests are fine; the error bound is checked.
                warnings.simplefilter("ignore", integrate.IntegrationWarning)
                part, err = integrate.quad(
                    integrand, left, right, epsabs=1e-14, epsrel=1e-12, limit=200
                )
            assert err < 1e-10, (alpha, beta, left, right, err)
            total += part
        out[i] = total
    return out


def monte_carlo(
    alpha: list[float], beta: list[float], n: int, seed: int
) -> tuple[FloatArray, FloatArray]:
    """Seeded Monte Carlo estimate of P(arm is max) and its standard errors.

    Draws are made in logit space, logit(theta) = log G_a - log G_b with Gamma
    variables, using log G_a = log G_{a+1} + log(U) / a so that tiny shapes (and
    draws within 1e-300 of 0 or 1) stay exact and ties cannot occur.
    """
    rng = np.random.default_rng(seed)
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)

    def log_gamma(shape: FloatArray) -> FloatArray:
        g = np.log(rng.gamma(shape + 1.0, size=(n, shape.size)))
        u = rng.random(size=(n, shape.size))
        result: FloatArray = g + np.log1p(-u) / shape
        return result

    draws = log_gamma(a) - log_gamma(b)
    winners = np.bincount(np.argmax(draws, axis=1), minlength=a.size)
    p = winners / n
    se: FloatArray = np.sqrt(np.maximum(p * (1.0 - p), 1.0 / n) / n)
    return p, se


# --------------------------------------------------------------------------- strategies


def _parameter() -> st.SearchStrategy[float]:
    """Beta parameter in [0.05, 5000]: log-uniform, small integers, or the bounds."""
    log_uniform = st.floats(math.log(0.05), math.log(5000.0)).map(
        lambda v: min(max(math.exp(v), 0.05), 5000.0)
    )
    integers = st.integers(1, 300).map(float)
    bounds = st.sampled_from([0.05, 5000.0])
    return st.one_of(log_uniform, integers, bounds)


@st.composite
def _arms(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    """K in 1..8 arms with parameters from ``_parameter``."""
    k = draw(st.integers(1, 8))
    alpha = draw(st.lists(_parameter(), min_size=k, max_size=k))
    beta = draw(st.lists(_parameter(), min_size=k, max_size=k))
    return alpha, beta


# --------------------------------------------------------------------------- tests


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [
        (FIELD_ALPHA, FIELD_BETA),
        ([0.05, 0.3, 2.0], [0.05, 0.1, 2.0]),
        ([1.0, 2000.0, 300.0, 0.5], [1.0, 2100.0, 280.0, 0.5]),
    ],
)
def test_reference_agrees_with_monte_carlo(alpha: list[float], beta: list[float]) -> None:
    """The quadrature reference itself matches a seeded Monte Carlo within 5 standard errors."""
    p, se = monte_carlo(alpha, beta, n=400_000, seed=12345)
    ref = reference_propensities(alpha, beta)
    assert abs(ref.sum() - 1.0) < 1e-9
    np.testing.assert_array_less(np.abs(ref - p), 5.0 * se)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_arms())
def test_matches_reference(arms: tuple[list[float], list[float]]) -> None:
    """Random arms in [0.05, 5000] match the quadrature reference within 1e-6 and sum to 1."""
    alpha, beta = arms
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    assert got.shape == (len(alpha),)
    assert got.dtype == np.float64
    assert np.all(got >= 0.0)
    assert abs(got.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [
        ([5000.0, 4990.0, 0.05, 1.0], [5000.0, 5000.0, 0.05, 1.0]),
        ([0.05, 0.05, 0.06], [0.05, 0.06, 0.05]),
        ([5000.0, 0.05], [0.05, 5000.0]),
        ([2500.0, 2600.0, 2550.0], [2500.0, 2400.0, 2450.0]),
        ([0.05] * 8, [5000.0, 4000.0, 3000.0, 0.05, 0.06, 1.0, 100.0, 5000.0]),
    ],
)
def test_matches_reference_on_extreme_states(alpha: list[float], beta: list[float]) -> None:
    """Hand-picked extreme states (peaked next to flat, tiny parameters) match the reference."""
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("alpha", "beta", "seed"),
    [
        (FIELD_ALPHA, FIELD_BETA, 1),
        ([1.0] * 6, [1.0] * 6, 2),
        ([1.0, 0.5, 2000.0, 300.0, 3.0, 1.0], [1.0, 0.5, 2100.0, 280.0, 2.0, 1.0], 3),
        ([0.05, 0.2, 0.05], [0.05, 0.5, 0.1], 4),
    ],
)
def test_monte_carlo(alpha: list[float], beta: list[float], seed: int) -> None:
    """A seeded Monte Carlo with 10^6 draws agrees within 5 standard errors."""
    p, se = monte_carlo(alpha, beta, n=1_000_000, seed=seed)
    got = thompson_propensities(alpha, beta)
    np.testing.assert_array_less(np.abs(got - p), 5.0 * se)


def test_closed_forms() -> None:
    """Known closed forms: uniform arms split evenly, Beta(2,1) vs Beta(1,1) gives 2/3."""
    np.testing.assert_allclose(thompson_propensities([1.0] * 5, [1.0] * 5), 0.2, atol=1e-12)
    np.testing.assert_allclose(
        thompson_propensities([2, 1], [1, 1]), [2.0 / 3.0, 1.0 / 3.0], atol=1e-12
    )
    # P(Beta(a,1) > Beta(1,1)) = a / (a + 1), also for fractional a.
    np.testing.assert_allclose(
        thompson_propensities([0.3, 1.0], [1.0, 1.0]), [0.3 / 1.3, 1.0 / 1.3], atol=1e-12
    )


def test_single_arm() -> None:
    """K == 1 returns [1.0] whatever the parameters."""
    for a, b in [(1.0, 1.0), (0.05, 5000.0), (5000.0, 0.05)]:
        got = thompson_propensities([a], [b])
        assert got.tolist() == [1.0]


def test_accepts_numpy_arrays_and_integers() -> None:
    """Numpy arrays and integer lists give the same float64 result."""
    from_lists = thompson_propensities(FIELD_ALPHA, FIELD_BETA)
    from_ints = thompson_propensities(
        np.array(FIELD_ALPHA, dtype=np.int64), np.array(FIELD_BETA, dtype=np.int64)
    )
    assert from_ints.dtype == np.float64
    np.testing.assert_array_equal(from_lists, from_ints)


@settings(max_examples=60, deadline=None)
@given(_arms(), st.randoms(use_true_random=False))
def test_permutation_equivariance(arms: tuple[list[float], list[float]], rnd: object) -> None:
    """Permuting the arms permutes the result."""
    alpha, beta = arms
    order = list(range(len(alpha)))
    rnd.shuffle(order)  # type: ignore[attr-defined]
    got = thompson_propensities(alpha, beta)
    permuted = thompson_propensities([alpha[i] for i in order], [beta[i] for i in order])
    np.testing.assert_allclose(permuted, got[order], rtol=0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [
        ([1.0] * 6, [1.0] * 6),
        ([19.0, 63.0, 19.0, 63.0], [27.0, 37.0, 27.0, 37.0]),
        ([0.05, 5000.0, 0.05], [0.05, 4000.0, 0.05]),
        ([3.5] * 64, [2.25] * 64),
    ],
)
def test_identical_arms_get_equal_shares(alpha: list[float], beta: list[float]) -> None:
    """Arms with identical parameters receive (numerically) identical shares."""
    got = thompson_propensities(alpha, beta)
    for value in set(zip(alpha, beta, strict=True)):
        shares = [got[i] for i, pair in enumerate(zip(alpha, beta, strict=True)) if pair == value]
        np.testing.assert_allclose(shares, shares[0], rtol=1e-12, atol=1e-15)
    assert abs(got.sum() - 1.0) < 1e-12


def test_many_arms() -> None:
    """32 mixed arms match the reference; 64 arms stay non-negative and sum to 1."""
    rng = np.random.default_rng(7)
    alpha = np.exp(rng.uniform(math.log(0.05), math.log(5000.0), 32)).tolist()
    beta = np.exp(rng.uniform(math.log(0.05), math.log(5000.0), 32)).tolist()
    got = thompson_propensities(alpha, beta)
    assert np.all(got >= 0.0)
    assert abs(got.sum() - 1.0) < 1e-12
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)
    wide = thompson_propensities(alpha + beta, beta + alpha)
    assert wide.shape == (64,)
    assert np.all(wide >= 0.0)
    assert abs(wide.sum() - 1.0) < 1e-12


@pytest.mark.parametrize(
    ("alpha", "beta", "match"),
    [
        ([1.0, float("nan")], [1.0, 1.0], "alpha must be finite"),
        ([1.0, 1.0], [float("inf"), 1.0], "beta must be finite"),
        ([0.0, 1.0], [1.0, 1.0], "alpha must be > 0"),
        ([1.0, 1.0], [1.0, -2.0], "beta must be > 0"),
        ([1.0, 2.0], [1.0], "same shape"),
        ([], [], "at least one arm"),
        ([[1.0, 2.0]], [[1.0, 2.0]], "1-D"),
        (1.0, 1.0, "1-D"),
        (["a", "b"], [1.0, 1.0], "real numbers"),
    ],
)
def test_validation_errors(alpha: object, beta: object, match: str) -> None:
    """Invalid inputs raise ValueError with a message naming the problem."""
    with pytest.raises(ValueError, match=match):
        thompson_propensities(alpha, beta)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- fast path and fallback

TYPICAL_STATES = [
    ([1.0] * 6, [1.0] * 6),
    (FIELD_ALPHA, FIELD_BETA),
    ([1.0, 0.5, 2000.0, 300.0, 3.0, 1.0], [1.0, 0.5, 2100.0, 280.0, 2.0, 1.0]),
    ([1.0, 2.0, 3.0, 1.0, 1.0, 4.0], [1.0, 1.0, 2.0, 3.0, 5.0, 1.0]),
    ([2.5, 30.25, 0.5, 7.75], [1.5, 12.0, 0.75, 9.25]),
]

# Skewed arms with long exponential tails need more panels than the fast grid
# allows; the piecewise grid (or else the careful path) answers, and exactly.
HARD_STATES = [
    ([27.37, 4.07, 0.32, 0.07, 13.77, 0.06], [0.05, 3.3, 7.72, 2.14, 14.01, 31.93]),
    ([5000.0, 0.05, 1.0], [0.05, 5000.0, 1.0]),
    ([0.05, 300.0, 20.0], [4000.0, 0.2, 20.0]),
]


def _fast_result(alpha: list[float], beta: list[float]) -> FloatArray | None:
    """The fast path's own answer (None when it defers to the careful path)."""
    both = propensity._validate(alpha, beta)
    return propensity._fast(both, len(alpha))


@pytest.mark.parametrize(("alpha", "beta"), TYPICAL_STATES)
def test_typical_states_take_the_fast_path(alpha: list[float], beta: list[float]) -> None:
    """Common states are answered by the fast path, within 1e-6 of the reference."""
    got = _fast_result(alpha, beta)
    assert got is not None
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)
    np.testing.assert_array_equal(thompson_propensities(alpha, beta), got)


@pytest.mark.parametrize(("alpha", "beta"), HARD_STATES)
def test_hard_states_fall_back_to_the_careful_path(alpha: list[float], beta: list[float]) -> None:
    """Very skewed states overflow the fast grid; the piecewise grid and the careful path
    both match the reference."""
    both = propensity._validate(alpha, beta)
    k = len(alpha)
    logits = propensity._logit_quantiles(both, k, propensity._TAIL).tolist()
    assert propensity._fast_edges(logits, both.tolist(), k) == []
    piecewise = propensity._piecewise_edges(logits, both.tolist(), k)
    assert 0 < len(piecewise) - 1 <= propensity._FAST_MAX_PANELS
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)
    careful = propensity._careful(both, k)
    np.testing.assert_allclose(careful, ref / ref.sum(), rtol=0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("alpha", "beta"),
    [*TYPICAL_STATES, ([3.0, 8.0, 1.0], [1.0, 2.0, 1.0]), ([0.3, 40.0], [0.4, 35.0])],
)
def test_too_coarse_fast_grid_is_caught(
    alpha: list[float], beta: list[float], monkeypatch: pytest.MonkeyPatch
) -> None:
    """With the curvature and slope limits switched off (pole rule only), the a-posteriori
    checks still keep every answer within 1e-6 of the reference."""
    monkeypatch.setattr(propensity, "_FAST_CURV", 1e6)
    monkeypatch.setattr(propensity, "_FAST_SLOPE", 1e6)
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)


def test_checks_reject_a_coarse_grid(monkeypatch: pytest.MonkeyPatch) -> None:
    """The field-study state on a pole-rule-only grid is rejected by the checks, not answered."""
    monkeypatch.setattr(propensity, "_FAST_CURV", 1e6)
    monkeypatch.setattr(propensity, "_FAST_SLOPE", 1e6)
    both = propensity._validate(FIELD_ALPHA, FIELD_BETA)
    logits = special.logit(special.betaincinv(both, np.r_[both[6:], both[:6]], propensity._TAIL))
    assert propensity._fast_edges(logits.tolist(), both.tolist(), 6)
    assert propensity._fast(both, 6) is None


@st.composite
def _posteriors(draw: st.DrawFn) -> tuple[list[float], list[float]]:
    """Bandit posteriors: prior (1, 1) plus (possibly fractional) successes and failures."""
    k = draw(st.integers(2, 8))
    alpha, beta = [], []
    for _ in range(k):
        pulls = draw(st.floats(0.0, 3000.0))
        rate = draw(st.floats(0.02, 0.98))
        alpha.append(1.0 + pulls * rate)
        beta.append(1.0 + pulls * (1.0 - rate))
    return alpha, beta


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_posteriors())
def test_posteriors_match_reference(arms: tuple[list[float], list[float]]) -> None:
    """Bandit-like posteriors (the fast path's domain) match the reference within 1e-6."""
    alpha, beta = arms
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    assert np.all(got >= 0.0)
    assert abs(got.sum() - 1.0) < 1e-12
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)


@pytest.mark.parametrize(
    ("alpha", "beta", "match"),
    [
        ([float("nan"), 1.0, 2.0], [1.0, 1.0, 1.0], "alpha must be finite"),
        ([1.0, 1.0, 2.0], [1.0, 1.0, float("nan")], "beta must be finite"),
        ([1.0, 1.0], [float("-inf"), 1.0], "beta must be finite"),
        ([1.0, 2.0], [[1.0, 2.0]], "1-D"),
        ([[1.0, 2.0], [3.0, 4.0]], [[1.0, 2.0], [3.0, 4.0]], "1-D"),
    ],
)
def test_more_validation_errors(alpha: object, beta: object, match: str) -> None:
    """NaN in any position, -inf and mixed shapes are rejected with the right message."""
    with pytest.raises(ValueError, match=match):
        thompson_propensities(alpha, beta)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [11, 12])
def test_sixteen_posteriors(seed: int) -> None:
    """Sixteen bandit posteriors (the fast path's largest K) match the reference within 1e-6."""
    rng = np.random.default_rng(seed)
    pulls = rng.uniform(0.0, 2000.0, 16)
    rate = rng.uniform(0.3, 0.7, 16)
    alpha = (1.0 + pulls * rate).tolist()
    beta = (1.0 + pulls * (1.0 - rate)).tolist()
    assert _fast_result(alpha, beta) is not None
    got = thompson_propensities(alpha, beta)
    ref = reference_propensities(alpha, beta)
    np.testing.assert_allclose(got, ref / ref.sum(), rtol=0.0, atol=1e-6)


# -- the documented cap on exact propensities (issue 24: 3,000 arms took 78 s and 6.9 GB) --


def test_exact_propensities_refuse_more_arms_than_the_documented_cap() -> None:
    from speechbandit.errors import InvalidArgumentError
    from speechbandit.propensity import MAX_EXACT_ARMS

    k = MAX_EXACT_ARMS + 1
    with pytest.raises(InvalidArgumentError, match=r"at most 1024 arms, got 1025.*monte-carlo"):
        thompson_propensities(np.ones(k), np.ones(k))


def test_monte_carlo_propensities_take_any_number_of_arms_and_agree_with_exact() -> None:
    alpha, beta = [3.0, 2.0, 1.0, 5.0], [1.0, 2.0, 4.0, 5.0]
    exact = thompson_propensities(alpha, beta)
    draws = 200_000
    estimate = thompson_propensities(alpha, beta, method="monte-carlo", draws=draws, seed=3)
    se = np.sqrt(exact * (1 - exact) / draws)
    assert np.all(np.abs(estimate - exact) <= 6 * se + 1e-12)
    assert estimate.sum() == pytest.approx(1.0)
    # Seeded: the same seed gives the same estimate.
    again = thompson_propensities(alpha, beta, method="monte-carlo", draws=draws, seed=3)
    assert np.array_equal(estimate, again)
    many = thompson_propensities(
        np.ones(3000), np.ones(3000), method="monte-carlo", draws=500, seed=1
    )
    assert many.shape == (3000,) and many.sum() == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"method": "mc"}, "method must be 'exact' or 'monte-carlo'"),
        ({"method": "monte-carlo", "draws": 0}, "draws must be a whole number"),
        ({"method": "monte-carlo", "draws": 2.5}, "draws must be a whole number"),
        ({"method": "monte-carlo", "seed": -1}, "seed must be"),
        ({"method": "monte-carlo", "seed": "7"}, "seed must be"),
    ],
)
def test_propensity_options_are_checked(options: dict[str, object], match: str) -> None:
    from speechbandit.errors import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match=match):
        thompson_propensities([1.0, 2.0], [1.0, 1.0], **options)  # type: ignore[arg-type]


def test_a_thompson_policy_past_the_cap_says_so_when_asked_for_propensities() -> None:
    from speechbandit import NamedArm, ThompsonSampling
    from speechbandit.errors import InvalidArgumentError

    policy = ThompsonSampling([NamedArm(f"a{i}") for i in range(1100)], seed=0)
    policy.select()  # deciding needs no propensities
    with pytest.raises(InvalidArgumentError, match="at most 1024 arms"):
        policy.propensities()
