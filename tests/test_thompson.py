"""Thompson sampling: the posterior maths, forgetting, and the paper's outcome."""

from __future__ import annotations

import json
import math
from collections import Counter
from datetime import UTC, datetime

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import (
    SPEECH_ARMS,
    Beta,
    ColdStart,
    InvalidArgumentError,
    NamedArm,
    ThompsonSampling,
)

from .strategies import forgetting_factors, priors, rewards

ARMS = [NamedArm("a"), NamedArm("b"), NamedArm("c")]
updates = st.lists(st.tuples(st.sampled_from(["a", "b", "c"]), rewards), max_size=60)


@given(prior=priors, history=updates, order=st.randoms(use_true_random=False))
def test_conjugate_whatever_the_order(
    prior: tuple[float, float], history: list[tuple[str, float]], order: object
) -> None:
    """With lambda = 1 the posterior is Beta(alpha0 + successes, beta0 + failures) in any order."""
    shuffled = list(history)
    order.shuffle(shuffled)  # type: ignore[attr-defined]
    forward, backward = ThompsonSampling(ARMS, prior=prior), ThompsonSampling(ARMS, prior=prior)
    for name, r in history:
        forward.update(name, r)
    for name, r in shuffled:
        backward.update(name, r)
    for arm in ARMS:
        wins = math.fsum(r for name, r in history if name == arm.name)
        plays = sum(1 for name, _ in history if name == arm.name)
        for policy in (forward, backward):
            post = policy.posterior(arm)
            assert post.alpha == pytest.approx(prior[0] + wins, rel=1e-12, abs=1e-12)
            assert post.beta == pytest.approx(prior[1] + plays - wins, rel=1e-12, abs=1e-12)


@given(prior=priors, history=updates)
def test_evidence_grows_by_exactly_one_per_update(
    prior: tuple[float, float], history: list[tuple[str, float]]
) -> None:
    """alpha + beta of the played arm grows by exactly 1 per update (fractional rewards too)."""
    policy = ThompsonSampling(ARMS, prior=prior)
    for name, r in history:
        before = policy.posterior(name)
        policy.update(name, r)
        after = policy.posterior(name)
        assert after.alpha + after.beta == pytest.approx(before.alpha + before.beta + 1, rel=1e-12)


@given(
    prior=priors,
    lam=forgetting_factors,
    discount=st.sampled_from(["played", "all"]),
    history=st.lists(st.tuples(st.sampled_from(["a", "b", "c"]), rewards), max_size=300),
)
def test_forgetting_bounds_evidence_and_keeps_parameters_positive(
    prior: tuple[float, float], lam: float, discount: str, history: list[tuple[str, float]]
) -> None:
    """With lambda < 1 evidence stays bounded and parameters > 0.

    The paper's rule keeps alpha + beta below max(alpha0 + beta0, 1/(1 - lambda)) + 1;
    discounting every arm toward its prior keeps it below alpha0 + beta0 + 1/(1 - lambda).
    """
    policy = ThompsonSampling(ARMS, prior=prior, forgetting=lam, discount=discount)  # type: ignore[arg-type]
    if discount == "played":
        bound = max(prior[0] + prior[1], 1.0 / (1.0 - lam)) + 1.0
    else:
        bound = prior[0] + prior[1] + 1.0 / (1.0 - lam)
    for name, r in history:
        policy.update(name, r)
        for arm in ARMS:
            post = policy.posterior(arm)
            assert post.alpha > 0 and post.beta > 0
            assert post.alpha + post.beta <= bound * (1 + 1e-12)


def test_paper_update_rule_with_forgetting() -> None:
    """The played arm follows alpha <- lambda alpha + r, beta <- lambda beta + (1 - r) alone."""
    policy = ThompsonSampling(ARMS, prior=(2.0, 3.0), forgetting=0.5)
    policy.update("a", 1.0)
    assert policy.posterior("a") == Beta(2.0, 1.5)
    policy.update("a", 0.25)
    assert policy.posterior("a") == Beta(1.25, 1.5)
    assert policy.posterior("b") == Beta(2.0, 3.0)


def test_discount_all_pulls_every_arm_toward_its_prior() -> None:
    """discount='all' shrinks every arm's evidence toward its prior on each update."""
    policy = ThompsonSampling(ARMS, prior=(1.0, 1.0), forgetting=0.5, discount="all")
    policy.update("a", 1.0)  # a: 1 + 0.5 * 0 + 1 = 2
    policy.update("b", 1.0)  # a: 1 + 0.5 * (2 - 1) = 1.5
    assert policy.posterior("a") == Beta(1.5, 1.0)
    assert policy.posterior("b") == Beta(2.0, 1.0)
    for _ in range(200):
        policy.update("b", 0.0)
    assert policy.posterior("a").alpha == pytest.approx(1.0)  # back at the prior, not at 0
    assert policy.posterior("b").beta == pytest.approx(1.0 + 1.0 / (1.0 - 0.5))


def test_half_life_forgets_by_wall_clock_time() -> None:
    """An idle night forgets by its length; a busy hour of 300 visitors barely forgets."""
    start = datetime(2026, 3, 1, 9, 0, tzinfo=UTC).timestamp()
    hour = 3600.0
    busy = ThompsonSampling(ARMS, half_life=8 * hour)
    for visitor in range(300):
        busy.update("a", 1.0, timestamp=start + visitor * 12.0)  # one per 12 s
    evidence = busy.posterior("a").alpha - 1.0
    assert evidence > 0.95 * 300 * 0.5 ** (1 / 8)  # at most an hour's decay

    idle = ThompsonSampling(ARMS, half_life=8 * hour)
    idle.update("a", 1.0, timestamp=start)
    idle.update("a", 1.0, timestamp=start + 16 * hour)  # two half-lives later
    assert idle.posterior("a").alpha == pytest.approx(1.0 + 0.25 + 1.0)
    assert idle.posterior("b") == Beta(1.0, 1.0)


def test_half_life_accepts_datetimes_and_rejects_naive_ones() -> None:
    """timestamp may be an aware datetime; naive datetimes and junk are errors changing nothing."""
    policy = ThompsonSampling(ARMS, half_life=60.0)
    policy.update("a", 1.0, timestamp=datetime(2026, 1, 1, tzinfo=UTC))
    policy.update("a", 1.0, timestamp=datetime(2026, 1, 1, 0, 1, tzinfo=UTC))
    assert policy.posterior("a").alpha == pytest.approx(1.0 + 0.5 + 1.0)
    before = policy.to_dict()
    for bad in (datetime(2026, 1, 1), "noon", float("nan")):
        with pytest.raises(InvalidArgumentError):
            policy.update("a", 1.0, timestamp=bad)  # type: ignore[arg-type]
    assert policy.to_dict() == before


@pytest.mark.parametrize(
    "options",
    [
        {"forgetting": 0.0},
        {"forgetting": 1.5},
        {"forgetting": float("nan")},
        {"prior": (0.0, 1.0)},
        {"prior": (1.0,)},
        {"prior": {"a": (1.0, 1.0)}},
        {"prior": {"a": (1, 1), "b": (1, 1), "c": (1, 1), "zz": (1, 1)}},
        {"discount": "some"},
        {"discount": "all"},
        {"half_life": 0.0},
        {"half_life": float("inf")},
        {"seed": -1},
        {"seed": "seven"},
    ],
)
def test_rejects_bad_configuration(options: dict[str, object]) -> None:
    """Out-of-range forgetting, bad priors, unknown modes and bad seeds are clear errors."""
    with pytest.raises(InvalidArgumentError):
        ThompsonSampling(ARMS, **options)  # type: ignore[arg-type]


def test_per_arm_prior_mapping_and_added_arm_prior() -> None:
    """A per-arm prior mapping is used; an added arm starts at the prior it is given."""
    policy = ThompsonSampling(ARMS, prior={"a": (2, 2), "b": Beta(1, 4), ARMS[2]: (3, 1)})
    assert policy.posterior("b") == Beta(1, 4)
    assert policy.prior("c") == Beta(3, 1)
    policy.add_arm(NamedArm("d"), prior=(5, 5))
    policy.add_arm(NamedArm("e"))
    assert policy.posterior("d") == Beta(5, 5)
    assert policy.posterior("e") == Beta(1, 1)
    assert json.loads(json.dumps(policy.to_dict()))["config"]["prior"][3] == [5.0, 5.0]


def test_selection_frequencies_follow_exact_propensities() -> None:
    """Over many selections from one state, each arm's share matches its exact propensity."""
    policy = ThompsonSampling(
        SPEECH_ARMS,
        prior={
            a: p
            for a, p in zip(
                SPEECH_ARMS, [(3, 5), (4, 4), (9, 6), (20, 12), (2, 2), (5, 5)], strict=True
            )
        },
        seed=11,
    )
    shares = policy.propensities()
    draws = 20000
    counts = Counter(policy.select().name for _ in range(draws))
    for name, share in shares.items():
        assert abs(counts[name] / draws - share) < 5 * math.sqrt(share * (1 - share) / draws)


def test_block_draws_match_fresh_draws_in_distribution() -> None:
    """Selections with updates interleaved have the same arm-count distribution as numpy draws."""
    # Reference: the textbook loop, one fresh Beta draw per arm per round.
    rates = [0.3, 0.5, 0.55]

    def textbook(seed: int) -> int:
        rng = np.random.default_rng(seed)
        a, b = np.ones(3), np.ones(3)
        for _ in range(60):
            i = int(np.argmax(rng.beta(a, b)))
            r = float(rng.random() < rates[i])
            a[i] += r
            b[i] += 1 - r
        return i

    def ours(seed: int) -> int:
        policy = ThompsonSampling(ARMS, seed=seed)
        env = np.random.default_rng(10_000 + seed)
        for _ in range(60):
            arm = policy.select()
            i = ARMS.index(arm)
            policy.update(arm, float(env.random() < rates[i]))
        return i

    runs = 1500
    left = np.bincount([textbook(s) for s in range(runs)], minlength=3)
    right = np.bincount([ours(s) for s in range(runs)], minlength=3)
    from scipy.stats import chi2_contingency

    assert chi2_contingency(np.vstack([left, right])).pvalue > 0.001


def test_learns_the_papers_r_u_preference() -> None:
    """On the paper's R_u rates, Thompson sampling plays NC/ND far more than FC."""
    table = {
        "SC": (44, 18),
        "SD": (39, 19),
        "NC": (98, 62),
        "ND": (240, 146),
        "FC": (16, 6),
        "FD": (43, 24),
    }
    rates = {name: s / n for name, (n, s) in table.items()}
    totals: Counter[str] = Counter()
    for replication in range(20):
        policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=replication), 5, seed=replication)
        env = np.random.default_rng(1000 + replication)
        for _ in range(480):
            arm = policy.select()
            policy.update(arm, float(env.random() < rates[arm.name]))
            totals[arm.name] += 1
    assert totals["NC"] + totals["ND"] > 4 * totals["FC"]
