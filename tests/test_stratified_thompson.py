"""StratifiedThompson: separate strata, partial pooling by formula, exact propensities."""

from __future__ import annotations

import json
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import (
    SPEECH_ARMS,
    Beta,
    InvalidArgumentError,
    StratifiedThompson,
    policy_from_dict,
)
from speechbandit.context import PAPER_CONTEXT, ContextSpec, Continuous

NAMES = [a.name for a in SPEECH_ARMS]
LEVELS = {name: PAPER_CONTEXT.levels(name) for name in PAPER_CONTEXT.names}
full_contexts = st.fixed_dictionaries({n: st.sampled_from(v) for n, v in LEVELS.items()})
partial_contexts = st.fixed_dictionaries(
    {}, optional={n: st.sampled_from(v) for n, v in LEVELS.items()}
)
updates = st.lists(
    st.tuples(full_contexts, st.sampled_from(NAMES), st.sampled_from([0.0, 1.0, 2 / 3])),
    max_size=40,
)


@settings(max_examples=60, deadline=None)
@given(full_contexts, updates)
def test_a_context_that_never_occurs_never_changes_another_stratum(
    target: dict[str, str], history: list[tuple[dict[str, str], str, float]]
) -> None:
    """Unpooled, a stratum's posteriors change only with its own visitors' rewards."""
    policy = StratifiedThompson(SPEECH_ARMS, pooling="none", seed=0)
    before = policy.posteriors(target)
    own = {name: [1.0, 1.0] for name in NAMES}
    for context, arm, reward in history:
        if context == target:
            own[arm][0] += reward
            own[arm][1] += 1 - reward
            continue
        policy.update(arm, reward, context=context)
    assert all(policy.posteriors(target)[n] == before[n] for n in NAMES) or any(
        c == target for c, _, _ in history
    )
    for context, arm, reward in history:
        if context == target:
            policy.update(arm, reward, context=context)
    after = policy.posteriors(target)
    for name in NAMES:
        assert math.isclose(after[name].alpha, own[name][0])
        assert math.isclose(after[name].beta, own[name][1])


@settings(max_examples=40, deadline=None)
@given(full_contexts, updates, st.floats(0.01, 50.0))
def test_partial_pooling_is_the_shrunk_posterior_of_the_others(
    target: dict[str, str], history: list[tuple[dict[str, str], str, float]], strength: float
) -> None:
    policy = StratifiedThompson(SPEECH_ARMS, strength=strength, prior=(2.0, 3.0), seed=0)
    own = {n: np.zeros(2) for n in NAMES}
    others = {n: np.zeros(2) for n in NAMES}
    for context, arm, reward in history:
        policy.update(arm, reward, context=context)
        (own if context == target else others)[arm] += (reward, 1 - reward)
    for name in NAMES:
        alpha, beta = 2.0 + others[name][0], 3.0 + others[name][1]
        keep = min(strength, alpha + beta) / (alpha + beta)
        expected = Beta(keep * alpha + own[name][0], keep * beta + own[name][1])
        got = policy.posterior(name, target)
        assert math.isclose(got.alpha, expected.alpha, rel_tol=1e-9, abs_tol=1e-12)
        assert math.isclose(got.beta, expected.beta, rel_tol=1e-9, abs_tol=1e-12)


def test_a_rare_stratum_starts_from_what_everyone_taught() -> None:
    policy = StratifiedThompson(SPEECH_ARMS, by=("motivation",), strength=10, seed=0)
    for _ in range(100):
        policy.update("NC", 1.0, context={"motivation": "function"})
        policy.update("SC", 0.0, context={"motivation": "function"})
    rare = policy.posteriors({"motivation": "education"})
    assert rare["NC"].mean > 0.9 and rare["SC"].mean < 0.1
    assert math.isclose(rare["NC"].alpha + rare["NC"].beta, 10.0)
    unpooled = StratifiedThompson(SPEECH_ARMS, by=("motivation",), pooling="none", seed=0)
    assert unpooled.posterior("NC", {"motivation": "education"}) == Beta(1.0, 1.0)


def test_missing_variables_merge_the_strata_that_agree() -> None:
    """A decision uses the strata matching what is known; a reward of unknown stratum, the pool."""
    policy = StratifiedThompson(SPEECH_ARMS, by=("group", "motivation"), pooling="none", seed=0)
    policy.update("ND", 1.0, context={"group": "single", "motivation": "education"})
    policy.update("ND", 0.0, context={"group": "single", "motivation": "function"})
    policy.update("ND", 1.0, context={"group": "group", "motivation": "function"})
    policy.update("ND", 1.0, context={"group": "single"})  # stratum unknown
    assert policy.posterior("ND", {"group": "single"}) == Beta(2.0, 2.0)
    assert policy.posterior("ND", {"motivation": "function"}) == Beta(2.0, 2.0)
    assert policy.posterior("ND") == Beta(4.0, 2.0)  # everyone: context-free Thompson sampling
    assert policy.posterior("ND", {}) == policy.posterior("ND", None)
    assert policy.posterior("ND", {"group": "single", "motivation": "curiosity"}) == Beta(1.0, 1.0)


@settings(max_examples=30, deadline=None)
@given(partial_contexts, updates, st.one_of(st.none(), st.sets(st.sampled_from(NAMES), min_size=1)))
def test_propensities_are_exact_and_sum_to_one(
    context: dict[str, str], history: list[Any], allowed: set[str] | None
) -> None:
    policy = StratifiedThompson(SPEECH_ARMS, seed=0)
    for c, arm, reward in history:
        policy.update(arm, reward, context=c)
    shares = policy.propensities(context, allowed=allowed)
    assert math.isclose(sum(shares.values()), 1.0, abs_tol=1e-9)
    if allowed is not None:
        assert all(shares[n] == 0.0 for n in NAMES if n not in allowed)


@settings(max_examples=25, deadline=None)
@given(full_contexts, updates, st.integers(0, 2**32 - 1))
def test_the_monte_carlo_standard_error_covers_the_exact_propensity(
    context: dict[str, str], history: list[Any], seed: int
) -> None:
    """Checked against the exact Beta quadrature: within 4.5 standard errors, every arm."""
    policy = StratifiedThompson(SPEECH_ARMS, seed=0)
    for c, arm, reward in history:
        policy.update(arm, reward, context=c)
    exact = policy.propensities(context)
    estimate = policy.propensities_with_error(context, seed=seed)
    assert estimate.max_standard_error < 0.005
    for name in NAMES:
        assert abs(estimate.values[name] - exact[name]) <= 4.5 * estimate.standard_errors[name]


def test_selection_frequencies_match_propensities() -> None:
    policy = StratifiedThompson(SPEECH_ARMS, seed=3)
    rng = np.random.default_rng(3)
    for _ in range(60):
        context = {
            "group": "single" if rng.random() < 0.5 else "group",
            "crowd": "no",
            "ask_direction": "no",
            "motivation": "function",
        }
        policy.update(NAMES[int(rng.integers(6))], float(rng.random() < 0.5), context=context)
    context = {"group": "single", "crowd": "no", "ask_direction": "no", "motivation": "function"}
    shares = policy.propensities(context)
    draws = 6000
    counts = Counter(policy.select(context).name for _ in range(draws))
    for name, share in shares.items():
        assert abs(counts[name] / draws - share) < 6 * math.sqrt(
            max(share * (1 - share), 1e-4) / draws
        )


@pytest.mark.parametrize(
    "kwargs",
    [
        {"by": ("mood",)},
        {"by": ("crowd", "crowd")},
        {"by": "crowd"},
        {"by": ()},
        {"pooling": "full"},
        {"strength": -1},
        {"strength": 0},
        {"prior": (0, 1)},
        {"prior": 1},
        {"by": ("people",), "spec": ContextSpec({"people": Continuous("people")})},
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, Any]) -> None:
    with pytest.raises(InvalidArgumentError):
        StratifiedThompson(SPEECH_ARMS, **kwargs)


def test_kind_strata_and_stored_form() -> None:
    policy = StratifiedThompson(SPEECH_ARMS, by=("group", "motivation"), seed=1)
    assert policy.kind == "stratified-thompson" and policy.strata == 8
    for _ in range(3):
        policy.update("ND", 1.0, context={"group": "single", "motivation": "education"})
    policy.update("SC", 1.0, context={"crowd": "yes"})
    clone = policy_from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.to_dict() == policy.to_dict()
    context = {"group": "single"}
    assert [clone.select(context).name for _ in range(20)] == [
        policy.select(context).name for _ in range(20)
    ]
    assert policy.best_arm({"group": "single", "motivation": "education"}).name == "ND"
