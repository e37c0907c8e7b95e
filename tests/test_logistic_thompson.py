"""LogisticThompson: the prior with no data, learning toward outcomes, exact propensities."""

from __future__ import annotations

import json
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, LogisticThompson, policy_from_dict
from speechbandit.context import PAPER_CONTEXT
from speechbandit.errors import ContextError

NAMES = [a.name for a in SPEECH_ARMS]
LEVELS = {name: PAPER_CONTEXT.levels(name) for name in PAPER_CONTEXT.names}
contexts = st.fixed_dictionaries({}, optional={n: st.sampled_from(v) for n, v in LEVELS.items()})
full_contexts = st.fixed_dictionaries({n: st.sampled_from(v) for n, v in LEVELS.items()})
precisions = st.floats(0.05, 50.0)
covariances = st.sampled_from(["diagonal", "full"])


def _random_history(policy: LogisticThompson, seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(n):
        context = {k: v[int(rng.integers(len(v)))] for k, v in LEVELS.items()}
        policy.update(NAMES[int(rng.integers(6))], float(rng.random() < 0.5), context=context)


@settings(max_examples=40, deadline=None)
@given(contexts, precisions, precisions, covariances, st.sampled_from(NAMES))
def test_no_data_gives_the_prior(
    context: dict[str, str], prior: float, interaction: float, covariance: Any, arm: str
) -> None:
    """With no data the log-odds are N(0, x'x / prior + ...): the prior, whatever the context."""
    policy = LogisticThompson(
        SPEECH_ARMS,
        PAPER_CONTEXT,
        prior_precision=prior,
        interaction_precision=interaction,
        covariance=covariance,
        seed=0,
    )
    x = PAPER_CONTEXT.encode(context)
    shared = float(x @ x) / prior
    own = x[0] ** 2 / prior + float(x[1:] @ x[1:]) / interaction
    prediction = policy.posterior(arm, context)
    assert prediction.logit_mean == 0.0
    assert math.isclose(prediction.logit_sd, math.sqrt(shared + own), rel_tol=1e-12)
    assert prediction.probability == 0.5
    assert math.isclose(prediction.low, 1.0 - prediction.high, rel_tol=1e-6, abs_tol=1e-15)
    for column, (mean, sd) in policy.coefficients(arm).items():
        expected = 1 / prior + (1 / prior if column == "intercept" else 1 / interaction)
        assert mean == 0.0 and math.isclose(sd, math.sqrt(expected))


@settings(max_examples=40, deadline=None)
@given(
    full_contexts,
    st.sampled_from(NAMES),
    st.sampled_from([0.0, 1.0]),
    covariances,
    st.integers(0, 40),
    st.floats(0.5, 1.0),
)
def test_the_posterior_mean_moves_toward_the_outcome(
    context: dict[str, str],
    arm: str,
    outcome: float,
    covariance: Any,
    history: int,
    forgetting: float,
) -> None:
    """A success raises the arm's predicted log-odds in that context, a failure lowers it."""
    policy = LogisticThompson(SPEECH_ARMS, covariance=covariance, forgetting=forgetting, seed=0)
    _random_history(policy, history, history)
    before = policy.posterior(arm, context)
    policy.update(arm, outcome, context=context)
    after = policy.posterior(arm, context)
    if outcome:
        assert after.logit_mean > before.logit_mean
    else:
        assert after.logit_mean < before.logit_mean
    if forgetting == 1.0:
        assert after.logit_sd < before.logit_sd


def test_it_learns_a_planted_interaction() -> None:
    """ND wins for single visitors, FC for groups: after 1,500 visitors each gets its arm."""
    policy = LogisticThompson(SPEECH_ARMS, seed=4)
    rng = np.random.default_rng(4)
    for _ in range(1500):
        group = "single" if rng.random() < 0.5 else "group"
        context = {"group": group, "crowd": "no"}
        arm = policy.select(context)
        best = "ND" if group == "single" else "FC"
        policy.update(
            arm, float(rng.random() < (0.8 if arm.name == best else 0.4)), context=context
        )
    assert policy.best_arm({"group": "single", "crowd": "no"}).name == "ND"
    assert policy.best_arm({"group": "group", "crowd": "no"}).name == "FC"
    single = policy.posterior("ND", {"group": "single", "crowd": "no"})
    assert single.low < 0.8 < single.high


@settings(max_examples=30, deadline=None)
@given(
    contexts,
    covariances,
    st.integers(0, 60),
    st.one_of(st.none(), st.sets(st.sampled_from(NAMES), min_size=1)),
)
def test_propensities_sum_to_one(
    context: dict[str, str], covariance: Any, history: int, allowed: set[str] | None
) -> None:
    policy = LogisticThompson(SPEECH_ARMS, covariance=covariance, seed=1)
    _random_history(policy, history, history)
    shares = policy.propensities(context, allowed=allowed)
    assert set(shares) == set(NAMES)
    assert math.isclose(sum(shares.values()), 1.0, abs_tol=1e-9)
    assert all(0.0 <= v <= 1.0 for v in shares.values())
    if allowed is not None:
        assert all(shares[n] == 0.0 for n in NAMES if n not in allowed)


@settings(max_examples=25, deadline=None)
@given(contexts, st.integers(0, 200), st.integers(0, 2**32 - 1))
def test_monte_carlo_standard_error_covers_the_exact_value(
    context: dict[str, str], history: int, seed: int
) -> None:
    """The exact propensities (Genz's, the default full covariance) lie within 4.5 standard
    errors of the Monte Carlo estimate."""
    policy = LogisticThompson(SPEECH_ARMS, seed=2)
    _random_history(policy, history, history)
    exact = policy.propensities(context)
    estimate = policy.propensities_with_error(context, seed=seed)
    assert estimate.samples == 10_240 and not estimate.exact
    assert estimate.max_standard_error < 0.005
    for name in NAMES:
        # The binomial standard error at the exact value (the estimate's own, from its
        # smoothed share, is too small where an arm won a handful of times by chance).
        p = exact[name]
        error = max(math.sqrt(p * (1 - p) / 10_240), estimate.standard_errors[name])
        assert abs(estimate.values[name] - p) <= 4.5 * error


@pytest.mark.parametrize("covariance", ["diagonal", "full"])
def test_selection_frequencies_match_propensities(covariance: Any) -> None:
    policy = LogisticThompson(SPEECH_ARMS, covariance=covariance, seed=5)
    _random_history(policy, 5, 80)
    context = {"crowd": "yes", "group": "single", "motivation": "education"}
    for allowed in (None, ["SC", "ND", "FD"]):
        shares = policy.propensities(context, allowed=allowed)
        draws = 6000
        counts = Counter(policy.select(context, allowed=allowed).name for _ in range(draws))
        for name, share in shares.items():
            error = math.sqrt(max(share * (1 - share), 1e-4) / draws)
            slack = 6 * error
            assert abs(counts[name] / draws - share) < slack, name


def test_full_covariance_propensities_depend_on_the_state_only() -> None:
    policy = LogisticThompson(SPEECH_ARMS, covariance="full", seed=3)
    _random_history(policy, 3, 30)
    first = policy.propensities({"crowd": "yes"})
    policy.select({"crowd": "yes"})
    assert policy.propensities({"crowd": "yes"}) == first
    clone = policy_from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.propensities({"crowd": "yes"}) == first
    estimate = policy.propensities_with_error({"crowd": "yes"}, seed=1)
    assert estimate.max_standard_error < 0.005


def test_forgetting_keeps_the_posterior_open() -> None:
    """With forgetting the evidence stays finite, so the posterior never closes."""
    plain = LogisticThompson(SPEECH_ARMS, seed=0)
    forgetful = LogisticThompson(SPEECH_ARMS, forgetting=0.95, seed=0)
    visitor = {"crowd": "no", "group": "single", "ask_direction": "no", "motivation": "function"}
    for policy in (plain, forgetful):
        for t in range(500):
            policy.update("ND", float(t % 2), context=visitor)
    kept = forgetful.posterior("ND", visitor).logit_sd
    assert kept > 3 * plain.posterior("ND", visitor).logit_sd
    for t in range(500):
        forgetful.update("ND", float(t % 2), context=visitor)
    assert math.isclose(forgetful.posterior("ND", visitor).logit_sd, kept, rel_tol=0.05)


def test_a_missing_variable_takes_the_shares_seen_so_far() -> None:
    """Marginalised: visitors were all in crowds, so an unknown crowd is treated as one."""
    policy = LogisticThompson(SPEECH_ARMS, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(400):
        crowd = "yes"
        policy.update("ND", float(rng.random() < 0.9), context={"crowd": crowd, "group": "group"})
        policy.update("ND", float(rng.random() < 0.1), context={"crowd": "no", "group": "single"})
    # Among visitors with a known crowd, half were in one; group is known for all of them.
    unknown = policy.posterior("ND", {"group": "group"}).logit_mean
    yes = policy.posterior("ND", {"group": "group", "crowd": "yes"}).logit_mean
    no = policy.posterior("ND", {"group": "group", "crowd": "no"}).logit_mean
    assert no < unknown < yes
    assert math.isclose(unknown, (yes + no) / 2, abs_tol=0.05 * (yes - no))


def test_bad_context_changes_nothing() -> None:
    policy = LogisticThompson(SPEECH_ARMS, seed=0)
    _random_history(policy, 0, 10)
    before = json.dumps(policy.to_dict())
    for bad in ({"mood": "happy"}, {"crowd": "maybe"}):
        with pytest.raises(ContextError):
            policy.update("SC", 1.0, context=bad)
        with pytest.raises(ContextError):
            policy.select(bad)
        with pytest.raises(ContextError):
            policy.propensities(bad)
    assert json.dumps(policy.to_dict()) == before


@pytest.mark.parametrize(
    "kwargs",
    [
        {"prior_precision": 0},
        {"interaction_precision": -1},
        {"exploration": 0},
        {"forgetting": 1.5},
        {"covariance": "sparse"},
        {"spec": {"crowd": ("no", "yes")}},
    ],
)
def test_bad_parameters_are_refused(kwargs: dict[str, Any]) -> None:
    with pytest.raises(InvalidArgumentError):
        LogisticThompson(SPEECH_ARMS, **kwargs)


def test_the_kind_and_the_stored_form() -> None:
    assert LogisticThompson.kind == "logistic-thompson"
    policy = LogisticThompson(SPEECH_ARMS, covariance="full", forgetting=0.9, seed=1)
    _random_history(policy, 1, 20)
    clone = policy_from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.to_dict() == policy.to_dict()
    ctx = {"crowd": "yes"}
    assert [clone.select(ctx).name for _ in range(30)] == [
        policy.select(ctx).name for _ in range(30)
    ]
    with pytest.raises(InvalidArgumentError, match="level"):
        policy.posterior("SC", level=1.0)
