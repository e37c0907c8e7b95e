"""Contextual learning you can trust (issue 28) and bounded numerics (issue 24, item 3).

The default LogisticThompson's intervals cover; full-covariance propensities are Genz's
orthant probabilities to 1 % relative; ``Prediction.probability`` is the exact predictive
mean; the "deployed from the first visitor" OPE estimand; bad contexts are ContextErrors
that change nothing, in every contextual policy and through a Learner.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import integrate, special, stats

from speechbandit import (
    SPEECH_ARMS,
    Learner,
    LinUCB,
    LogisticThompson,
    NamedArm,
    StratifiedThompson,
    ThompsonSampling,
    policy_from_dict,
)
from speechbandit.analysis import InteractionTable
from speechbandit.analysis.contextual_ope import deployed_values, evaluate_factories
from speechbandit.context import PAPER_CONTEXT, ContextSpec, Continuous
from speechbandit.errors import ContextError, InvalidArgumentError
from speechbandit.policies._contextual import (
    correlated_max_propensities,
    gaussian_max_propensities,
    predictive_mean,
    probit_approximation,
)

NAMES = [arm.name for arm in SPEECH_ARMS]
KINDS = [
    dict(zip(PAPER_CONTEXT.names, levels, strict=True))
    for levels in itertools.product(*(PAPER_CONTEXT.levels(n) for n in PAPER_CONTEXT.names))
]
ROWS = np.array([PAPER_CONTEXT.encode(kind) for kind in KINDS])


def _close_enough(value: np.ndarray, reference: np.ndarray, slack: np.ndarray | float) -> bool:
    """1 % relative (or 1e-6 absolute, so 1 % down to 1e-4), plus the reference's own noise."""
    return bool(np.all(np.abs(value - reference) <= np.maximum(0.01 * reference, 1e-6) + slack))


# -- 1. calibrated by default ---------------------------------------------------------


def test_the_default_is_the_full_covariance_and_old_stores_keep_theirs() -> None:
    assert "covariance='full'" in repr(LogisticThompson(SPEECH_ARMS, seed=0))
    diagonal = LogisticThompson(SPEECH_ARMS, covariance="diagonal", seed=0)
    diagonal.update("ND", 1.0, context={"crowd": "yes"})
    stored = json.loads(json.dumps(diagonal.to_dict()))
    again = policy_from_dict(stored)
    assert isinstance(again, LogisticThompson) and again.config()["covariance"] == "diagonal"
    assert again.to_dict() == diagonal.to_dict()


def _coverage_run(seed: int, visitors: int) -> tuple[int, int]:
    """A planted GLM of the paper's form; the default policy learns from its own choices."""
    rng = np.random.default_rng(seed)
    d = ROWS.shape[1]
    shared = np.concatenate([[-1.2], rng.normal(0.0, 0.5, d - 1)])
    own = np.concatenate([rng.normal(0.0, 0.4, (6, 1)), rng.normal(0.0, 0.5, (6, d - 1))], axis=1)
    truth = special.expit(ROWS @ (shared[:, None] + own.T))  # (32 kinds, 6 arms)
    policy = LogisticThompson(SPEECH_ARMS, seed=seed)
    for _ in range(visitors):
        k = int(rng.integers(len(KINDS)))
        arm = policy.select(KINDS[k])
        won = rng.random() < truth[k, NAMES.index(arm.name)]
        policy.update(arm, float(won), context=KINDS[k])
    covered = 0
    for k, kind in enumerate(KINDS):
        for a, name in enumerate(NAMES):
            p = policy.posterior(name, kind)
            covered += p.low <= truth[k, a] <= p.high
    return covered, len(KINDS) * len(NAMES)


@pytest.mark.slow
def test_the_default_posterior_covers_at_its_level_at_3000_visitors() -> None:
    """Measured 0.95-0.96 (benchmarks/contextual_coverage.py); the diagonal covered 0.91-0.93.

    Three planted GLMs, 576 intervals: at least 0.92 covered (generous for a 0.95 truth,
    whose share over three runs has a standard error of about 0.015).
    """
    runs = [_coverage_run(seed, 3000) for seed in (1000, 1001, 1002)]
    covered = sum(c for c, _ in runs) / sum(n for _, n in runs)
    assert covered >= 0.92, covered


# -- 2. exact full-covariance propensities ----------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    st.integers(2, 7),
    st.floats(0.0, 25.0),
    st.floats(0.05, 3.0),
    st.integers(0, 2**32 - 1),
)
def test_genz_matches_quadrature_when_the_correlation_is_a_common_shock(
    k: int, common: float, spread: float, seed: int
) -> None:
    """D + c 11': the common part never changes which draw is largest, so the independent
    quadrature (accurate to 1e-10) is the exact answer for a correlated covariance."""
    rng = np.random.default_rng(seed)
    means = rng.normal(0.0, spread, k)
    sds = rng.uniform(0.2, 2.0, k)
    covariance = np.diag(sds**2) + common
    exact = gaussian_max_propensities(means, sds)
    values, bounds, _ = correlated_max_propensities(means, covariance)
    assert _close_enough(values, exact, 0.0)
    assert math.isclose(values.sum(), 1.0, abs_tol=1e-12)
    assert np.all(bounds <= np.maximum(0.01 * values, 1e-6) * 1.001)


def test_genz_matches_the_bivariate_normal_with_three_arms() -> None:
    """Three correlated arms: two differences, a bivariate normal CDF (scipy's, deterministic)."""
    rng = np.random.default_rng(3)
    for _ in range(20):
        factor = rng.normal(0.0, 1.0, (3, 3))
        covariance = factor @ factor.T + 0.05 * np.eye(3)
        means = rng.normal(0.0, 2.0, 3)
        values, _, _ = correlated_max_propensities(means, covariance)
        reference = []
        for a in range(3):
            others = [j for j in range(3) if j != a]
            t = np.zeros((2, 3))
            t[np.arange(2), others] = 1.0
            t[:, a] = -1.0
            cdf = stats.multivariate_normal(t @ means, t @ covariance @ t.T).cdf(np.zeros(2))
            reference.append(float(cdf))
        assert _close_enough(values, np.array(reference), 1e-7)


def _learnt(seed: int, visitors: int) -> LogisticThompson:
    rng = np.random.default_rng(seed)
    rates = rng.uniform(0.05, 0.6, 6)
    policy = LogisticThompson(SPEECH_ARMS, seed=seed)
    for _ in range(visitors):
        kind = KINDS[int(rng.integers(len(KINDS)))]
        arm = policy.select(kind)
        policy.update(arm, float(rng.random() < rates[NAMES.index(arm.name)]), context=kind)
    return policy


def test_full_covariance_propensities_are_exact_and_deterministic() -> None:
    policy = _learnt(5, 200)
    context = {"crowd": "yes", "group": "single"}
    estimate = policy.propensities_with_error(context, method="exact")
    assert estimate.method == "genz" and estimate.exact
    assert policy.propensities(context) == estimate.values
    for name, value in estimate.values.items():
        assert estimate.standard_errors[name] <= max(0.01 * value, 1e-6) * 1.001
    clone = policy_from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.propensities(context) == estimate.values
    sampled = policy.propensities_with_error(context, seed=1)
    assert sampled.method == "monte-carlo" and not sampled.exact
    diagonal = LogisticThompson(SPEECH_ARMS, covariance="diagonal", seed=0)
    assert diagonal.propensities_with_error(method="exact").method == "quadrature"
    with pytest.raises(InvalidArgumentError):
        policy.propensities_with_error(context, method="guess")  # type: ignore[arg-type]


@pytest.mark.slow
def test_full_covariance_propensities_match_ten_million_draws() -> None:
    """Learnt states whose smallest propensities reach below 1e-3; the reference's own
    standard error (up to 3e-6 at 1e-4) is added to the 1 % tolerance, at 4.5 of them."""
    smallest = 1.0
    for seed, visitors, context in (
        (2, 300, {"group": "single", "motivation": "education"}),
        (4, 1500, {}),
    ):
        policy = _learnt(seed, visitors)
        x = policy._row(context)
        means, covariance = policy._scores(x)
        covariance = policy._exploration**2 * covariance
        values, _, _ = correlated_max_propensities(means, covariance)
        rng = np.random.default_rng(seed)
        factor = np.linalg.cholesky(covariance)
        counts = np.zeros(6)
        for _ in range(10):
            draws = means + rng.standard_normal((1_000_000, 6)) @ factor.T
            counts += np.bincount(draws.argmax(axis=1), minlength=6)
        reference = counts / 1e7
        noise = 4.5 * np.sqrt(np.maximum(reference, 1e-7) * (1 - reference) / 1e7)
        assert _close_enough(values, reference, noise), (values, reference)
        smallest = min(smallest, float(values.min()))
    assert smallest < 1e-3


# -- 4. the exact predictive mean ---------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(st.floats(-60.0, 60.0), st.floats(1e-4, 40.0))
def test_the_predictive_mean_is_the_gaussian_integral(mean: float, sd: float) -> None:
    def integrand(z: float) -> float:
        return float(special.expit(mean + sd * z)) * math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)

    kink = [-mean / sd] if abs(mean / sd) < 12 else None
    reference, _ = integrate.quad(integrand, -12, 12, epsabs=1e-12, limit=400, points=kink)
    assert abs(predictive_mean(mean, sd) - reference) < 1e-8


def test_the_prediction_is_exact_not_the_probit_approximation() -> None:
    assert math.isclose(predictive_mean(-4.0, 2.0), 0.0676676, abs_tol=1e-6)
    assert math.isclose(probit_approximation(-4.0, 4.0), 0.0762274, abs_tol=1e-6)
    policy = LogisticThompson(SPEECH_ARMS, seed=0)
    for _ in range(5):
        policy.update("ND", 0.0, context={"crowd": "yes"})
    p = policy.posterior("ND", {"crowd": "yes"})
    assert p.probability == predictive_mean(p.logit_mean, p.logit_sd)
    assert p.low < p.probability < p.high


# -- 3. OPE that says what it measures ----------------------------------------------------


def test_the_deployed_value_is_what_a_deployment_earns() -> None:
    """On a uniform log of a known world, the replay's interval covers the value of the
    policy deployed from its first visitor (simulated directly), which is below the
    frozen policy's value."""
    rates = {"A": 0.3, "B": 0.5, "C": 0.7}
    arms = [NamedArm(a) for a in rates]
    rng = np.random.default_rng(11)
    rows = []
    for chosen in rng.choice(list(rates), 600):
        won = int(rng.random() < rates[str(chosen)])
        rows.append(
            {
                "arm": str(chosen),
                "phase": "uniform",
                "condition": "uniform",
                "R_u": won,
                "propensity": 1 / 3,
            }  # fmt: skip
        )
    log = InteractionTable.from_rows(rows)
    factory = {"TS": lambda: ThompsonSampling(arms, seed=4)}
    (deployed,) = deployed_values(log, factory, signal="R_u", n_replays=60, seed=5)
    horizon = round(deployed.visitors)
    earned = []
    for run in range(100):
        policy = ThompsonSampling(arms, seed=run)
        world = np.random.default_rng(10_000 + run)
        total = 0.0
        for _ in range(horizon):
            arm = policy.select()
            reward = float(world.random() < rates[arm.name])
            policy.update(arm, reward)
            total += reward
        earned.append(total / horizon)
    truth = float(np.mean(earned))
    assert 160 <= horizon <= 240
    assert deployed.value.lower <= truth <= deployed.value.upper
    (frozen,) = evaluate_factories(log, factory, signal="R_u", n_bootstrap=200, seed=5)
    assert frozen.snips.value > truth
    with pytest.raises(InvalidArgumentError, match="uniform log"):
        skewed = [dict(r, propensity=0.5 if r["arm"] == "A" else 0.25) for r in rows]
        deployed_values(InteractionTable.from_rows(skewed), factory, signal="R_u", n_replays=20)


# -- issue 24, item 3: bounded numerics ---------------------------------------------------

PEOPLE = ContextSpec({"crowd": ("no", "yes"), "people": Continuous("people", center=3, scale=2)})


def _policies() -> list[Any]:
    return [
        LogisticThompson(SPEECH_ARMS, PEOPLE, seed=1),
        LogisticThompson(SPEECH_ARMS, PEOPLE, covariance="diagonal", seed=1),
        LinUCB(SPEECH_ARMS, PEOPLE, seed=1),
        StratifiedThompson(SPEECH_ARMS, by=("crowd",), spec=PEOPLE, seed=1),
    ]


@pytest.mark.parametrize("index", range(3))
def test_a_huge_context_value_is_refused_and_changes_nothing(index: int) -> None:
    """The hunt's {"people": 1e160}: a ContextError, before any state changes."""
    policy = _policies()[index]
    policy.update("ND", 1.0, context={"people": 4, "crowd": "yes"})
    before = json.dumps(policy.to_dict())
    for bad in (1e160, -1e160, 2e6 * 2 + 3):
        with pytest.raises(ContextError, match="people"):
            policy.update("ND", 1.0, context={"people": bad})
        with pytest.raises(ContextError, match="people"):
            policy.select({"people": bad})
        with pytest.raises(ContextError, match="people"):
            policy.propensities({"people": bad})
    assert json.dumps(policy.to_dict()) == before
    for _ in range(50):  # the edge of the range keeps the state finite
        arm = policy.select({"people": 2e6})
        policy.update(arm, 1.0, context={"people": 2e6 + 3})
    assert sum(policy.propensities({"people": -2e6 + 3}).values()) == pytest.approx(1.0)
    policy_from_dict(json.loads(json.dumps(policy.to_dict())))


def test_a_declared_range_is_the_bound() -> None:
    spec = ContextSpec({"people": Continuous("people", low=0, high=40)})
    assert spec.check({"people": 40}) == {"people": 40.0}
    with pytest.raises(ContextError, match=r"\[0, 40\]"):
        spec.check({"people": 41})
    assert ContextSpec.from_dict(spec.to_dict()) == spec
    assert PEOPLE.to_dict() == {
        "variables": {"crowd": ["no", "yes"], "people": {"center": 3.0, "scale": 2.0}}
    }
    with pytest.raises(InvalidArgumentError):
        Continuous("people", low=5, high=1)


def test_an_update_that_would_leave_the_state_non_finite_is_refused() -> None:
    """A state at the edge of floating point (variances near 1e300): refused, nothing changed."""
    for covariance in ("full", "diagonal"):
        policy = LogisticThompson(SPEECH_ARMS, PEOPLE, covariance=covariance, seed=0)
        policy._cov = policy._cov * 1e300
        before = json.dumps(policy.to_dict())
        with pytest.raises(ContextError, match="non-finite"):
            policy.update("ND", 1.0, context={"people": 2e6 + 3, "crowd": "yes"})
        assert json.dumps(policy.to_dict()) == before


def _nested(depth: int) -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value]
    return value


BAD_VALUES = st.one_of(
    st.sampled_from(
        [10**400, -(10**400), math.nan, math.inf, -math.inf, 1e160, "lots", b"x", True, None]
    ),
    st.builds(_nested, st.integers(1, 3000)),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
    st.floats(allow_nan=True, allow_infinity=True).filter(lambda v: not abs(v) <= 2e6),
    st.text(max_size=5),
)
BAD_CONTEXTS = st.one_of(
    st.fixed_dictionaries({"people": BAD_VALUES}),
    st.fixed_dictionaries({"crowd": BAD_VALUES.filter(lambda v: v is not None)}),
    st.fixed_dictionaries({"mood": BAD_VALUES}),
    st.sampled_from([[("crowd", "yes")], "crowd=yes", 7, _nested(2000)]),
)


def _is_good(context: Any) -> bool:
    try:
        PEOPLE.check(context)
    except ContextError:
        return False
    return True


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(BAD_CONTEXTS)
def test_every_bad_context_is_a_context_error_in_every_contextual_policy(context: Any) -> None:
    if _is_good(context):  # e.g. {"crowd": True}: a good context, not this test's business
        return
    for policy in _policies():
        before = json.dumps(policy.to_dict())
        with pytest.raises(ContextError):
            policy.update("ND", 1.0, context=context)
        with pytest.raises(ContextError):
            policy.select(context)
        with pytest.raises(ContextError):
            policy.propensities(context)
        assert json.dumps(policy.to_dict()) == before


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(BAD_CONTEXTS, min_size=1, max_size=6))
def test_bad_contexts_through_a_learner_never_close_it(
    tmp_path_factory: Any, bad: list[Any]
) -> None:
    path: Path = tmp_path_factory.mktemp("bounded") / "store.db"
    with Learner.open(path, LogisticThompson(SPEECH_ARMS, PEOPLE, seed=2)) as learner:
        first = learner.decide({"people": 5, "crowd": "no"})
        learner.reward(first.id, 1.0)
        for context in bad:
            if _is_good(context):
                continue
            with pytest.raises(ContextError):
                learner.decide(context)
        good = learner.decide({"people": 2e6 + 3})
        learner.reward(good.id, 0.0)
        state = learner.policy.to_dict()
    with Learner.open(path) as again:
        assert again.policy.to_dict() == state
        again.decide({"people": 1})
