"""Policies at the edges: exact selection where draws round alike, and hostile input.

Issue 17 item 1 (select follows its own propensities when posteriors are
extreme) and issues 11/12 for the policy layer (seed keyword-only, kinds,
counts bounded, every bad value a speechbandit error that changes nothing).
"""

from __future__ import annotations

import copy
import json
import math
from collections import Counter
from collections.abc import Callable
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import (
    KLUCB,
    SPEECH_ARMS,
    UCB1,
    Beta,
    ColdStart,
    InvalidArgumentError,
    NamedArm,
    StateFormatError,
    ThompsonSampling,
    Uniform,
    UnknownArmError,
    policy_from_dict,
)
from speechbandit.checks import MAX_COUNT
from speechbandit.propensity import MAX_PARAMETER, MIN_PARAMETER, thompson_propensities

ARMS = [NamedArm("a"), NamedArm("b"), NamedArm("c"), NamedArm("d")]
POLICIES: dict[str, Callable[[], Any]] = {
    "thompson": lambda: ThompsonSampling(SPEECH_ARMS, seed=1),
    "thompson-forgetting": lambda: ThompsonSampling(SPEECH_ARMS, forgetting=0.7, seed=1),
    "thompson-half-life": lambda: ThompsonSampling(SPEECH_ARMS, half_life=60.0, seed=1),
    "cold-start": lambda: ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), seed=2),
    "ucb1": lambda: UCB1(SPEECH_ARMS, seed=1),
    "klucb": lambda: KLUCB(SPEECH_ARMS, seed=1),
    "uniform": lambda: Uniform(SPEECH_ARMS, seed=1),
}


def _played(factory: Callable[[], Any], rounds: int = 30) -> Any:
    policy = factory()
    rng = np.random.default_rng(5)
    for t in range(rounds):
        policy.update(policy.select(), float(rng.random() < 0.6), timestamp=1_700_000_000.0 + t)
    return policy


def _frequencies_match(policy: Any, selections: int) -> None:
    """Empirical selection shares over ``selections`` selections vs propensities(), 5 s.e."""
    shares = policy.propensities()
    counts = Counter(policy.select().name for _ in range(selections))
    for name, share in shares.items():
        se = math.sqrt(max(share * (1.0 - share), 10.0 / selections) / selections)
        assert abs(counts[name] / selections - share) <= 5.0 * se, (name, share, counts)


# --------------------------------------------------------------------------- issue 17 item 1


def test_issue_reproduction_ties_at_one_are_split_evenly() -> None:
    """Two arms whose beta shrank below 0.05 under forgetting are chosen 50/50, as logged."""
    arms = [NamedArm("A"), NamedArm("B")]
    policy = ThompsonSampling(arms, forgetting=0.9, seed=1)
    for _ in range(40):
        policy.update(arms[0], 1.0)
        policy.update(arms[1], 1.0)
    assert policy.posterior("A").beta < 0.05
    assert policy.propensities() == pytest.approx({"A": 0.5, "B": 0.5}, abs=1e-9)
    restored = ThompsonSampling.from_dict(policy.to_dict())
    share = sum(restored.select().name == "A" for _ in range(20_000)) / 20_000
    assert abs(share - 0.5) < 5 * math.sqrt(0.25 / 20_000)


log_parameters = st.floats(math.log(MIN_PARAMETER), math.log(1e6)).map(
    lambda v: min(max(math.exp(v), MIN_PARAMETER), 1e6)
)
parameters = st.one_of(log_parameters, st.sampled_from([MIN_PARAMETER, 0.01, 1.0, 1e6]))


@st.composite
def extreme_policies(draw: st.DrawFn) -> Any:
    """Thompson samplers (bare or after a cold start) in extreme states.

    Either priors anywhere in [1e-3, 1e6], or states reached by forgetting
    down to 0.5 after runs of rewards (parameters shrunk to the 1e-3 floor).
    """
    k = draw(st.integers(2, 4))
    arms = ARMS[:k]
    if draw(st.booleans()):
        prior = {arm.name: (draw(parameters), draw(parameters)) for arm in arms}
        policy = ThompsonSampling(arms, prior=prior, seed=draw(st.integers(0, 2**32)))
    else:
        lam = draw(st.floats(0.5, 1.0))
        policy = ThompsonSampling(arms, forgetting=lam, seed=draw(st.integers(0, 2**32)))
        runs = draw(
            st.lists(st.tuples(st.integers(0, k - 1), st.sampled_from([0.0, 1.0])), max_size=8)
        )
        for position, reward in runs:
            for _ in range(draw(st.integers(1, 60))):
                policy.update(arms[position], reward)
    if draw(st.booleans()):
        return ColdStart(policy, pulls_per_arm=0, seed=3)
    return policy


@settings(max_examples=8, derandomize=True, deadline=None)
@given(extreme_policies())
def test_selection_frequencies_match_propensities_in_extreme_states(policy: Any) -> None:
    """10^5 selections from one state match the exact propensities within 5 standard errors."""
    _frequencies_match(policy, 100_000)


def test_every_draw_scale_is_exact_in_a_mixed_state() -> None:
    """Arms drawing Beta variates and arms drawing logits are compared on one scale."""
    prior = {"a": (2.0, 1e-3), "b": (5.0, 0.02), "c": (300.0, 2.0), "d": (1e-3, 1e-3)}
    _frequencies_match(ThompsonSampling(ARMS, prior=prior, seed=4), 100_000)


def test_exact_ties_are_broken_uniformly_at_random() -> None:
    """Draws that are exactly equal (forced here) go to each tied arm equally often."""
    policy = ThompsonSampling(ARMS[:3], seed=8)
    counts: Counter[str] = Counter()
    for _ in range(3000):
        policy._blocks = [[0.5], [0.5], [0.25]]  # next draws: a tie between a and b
        counts[policy.select().name] += 1
    assert counts["c"] == 0
    assert abs(counts["a"] - 1500) < 5 * math.sqrt(750)


def test_forgetting_keeps_parameters_at_the_floor() -> None:
    """However long the run of successes, beta stops at MIN_PARAMETER (where propensities hold)."""
    policy = ThompsonSampling(ARMS[:2], forgetting=0.5, seed=1)
    for _ in range(2000):
        policy.update("a", 1.0)
    assert policy.posterior("a").beta == MIN_PARAMETER
    assert policy.posterior("a").alpha == pytest.approx(2.0)


def test_resume_is_exact_with_logit_draws_pending() -> None:
    """A policy stored with pre-drawn logits continues exactly where it was."""
    policy = ThompsonSampling(ARMS, prior=(0.5, 0.5), seed=3)
    for _ in range(20):
        policy.select()
    copy_ = ThompsonSampling.from_dict(json.loads(json.dumps(policy.to_dict())))
    assert [policy.select().name for _ in range(200)] == [copy_.select().name for _ in range(200)]


def test_old_stored_draws_are_read_on_the_logit_scale() -> None:
    """A store from before logit draws (Beta variates for every arm) resumes with the same draws."""
    policy = ThompsonSampling(ARMS[:2], prior={"a": (0.5, 0.5), "b": (2.0, 2.0)}, seed=3)
    stored = policy.to_dict()
    stored["policy"] = "ThompsonSampling"
    del stored["state"]["logit_blocks"], stored["state"]["drawn"]
    stored["state"]["blocks"] = [[0.25, 0.75], [0.5]]
    stored["state"]["block_size"] = [4, 2]
    restored = policy_from_dict(stored)
    assert restored._blocks[0] == pytest.approx([math.log(1 / 3), math.log(3)], rel=1e-15)
    assert restored._blocks[1] == [0.5]
    assert restored.select().name == "a"  # logit(0.75) > logit(0.5)


# --------------------------------------------------------------------------- propensities' range


@pytest.mark.parametrize(
    ("alpha", "beta", "expected"),
    [
        ([2.0, 2.0], [1e-3, 2e-3], [2 / 3, 1 / 3]),  # the smaller beta wins twice as often
        ([1e-3, 5.0, 1e6], [1e-3, 5.0, 1e6], [0.5, 0.25, 0.25]),
        ([1e-3] * 4, [1e-3] * 4, [0.25] * 4),
    ],
)
def test_propensities_are_exact_down_to_the_floor(
    alpha: list[float], beta: list[float], expected: list[float]
) -> None:
    """States with mass beyond double precision of 0 and 1 (logits past +-700) stay exact."""
    np.testing.assert_allclose(thompson_propensities(alpha, beta), expected, atol=2e-3)


@pytest.mark.parametrize("bad", [1e308, 2e9, 1e-4, 5e-324])
def test_propensities_refuse_parameters_outside_the_range(bad: float) -> None:
    """Parameters outside [1e-3, 1e9] are a clear InvalidArgumentError, not a NaN."""
    with pytest.raises(InvalidArgumentError, match=r"must lie in \[0.001, 1e\+09\]"):
        thompson_propensities([1.0, bad], [1.0, 1.0])


def test_propensities_for_a_thousand_arms_are_pruned_and_exact() -> None:
    """1,000 bandit posteriors: arms without mass at the top get 0; the rest sum to 1."""
    rng = np.random.default_rng(1)
    pulls = rng.integers(0, 500, 1000)
    wins = rng.binomial(pulls, rng.uniform(0.2, 0.8, 1000))
    alpha, beta = 1.0 + wins, 1.0 + pulls - wins
    got = thompson_propensities(alpha, beta)
    assert got.shape == (1000,) and np.all(got >= 0.0)
    assert abs(got.sum() - 1.0) < 1e-12
    assert 0 < np.count_nonzero(got) < 1000
    # The pruned arms' mass is bounded: none of them reaches the leaders' range.
    leaders = np.argsort(got)[-3:]
    top = thompson_propensities(alpha[leaders], beta[leaders])
    assert np.all(top > 0.0)
    same = thompson_propensities(np.ones(1000), np.ones(1000))
    np.testing.assert_allclose(same, 1e-3, rtol=1e-9)


# --------------------------------------------------------------------------- construction


@pytest.mark.parametrize(
    "build",
    [
        lambda: ThompsonSampling(SPEECH_ARMS, 7),
        lambda: ThompsonSampling(SPEECH_ARMS, (1, 1), 1.0, 7),
        lambda: KLUCB(SPEECH_ARMS, 7),
        lambda: UCB1(SPEECH_ARMS, 7),
        lambda: Uniform(SPEECH_ARMS, 7),
        lambda: ColdStart(UCB1(SPEECH_ARMS), 5, 7),
    ],
)
def test_a_positional_seed_is_an_error_naming_seed(build: Callable[[], object]) -> None:
    """seed is keyword-only on every policy, and the error says so."""
    with pytest.raises(InvalidArgumentError, match="seed=7"):
        build()


def test_kinds_are_kebab_case_and_stored() -> None:
    """Each policy's kind is its name and its stored name; old class names still load."""
    kinds = {
        ThompsonSampling: "thompson",
        UCB1: "ucb1",
        KLUCB: "klucb",
        Uniform: "uniform",
        ColdStart: "cold-start",
    }
    for cls, kind in kinds.items():
        assert cls.kind == kind
        for params in cls._unit_test_params():
            policy = cls(**params)
            assert policy.name == kind
            stored = policy.to_dict()
            assert stored["policy"] == kind
            legacy = copy.deepcopy(stored)
            legacy["policy"] = cls.__name__
            if cls is ColdStart:
                inner = legacy["state"]["policy"]
                inner["policy"] = type(policy.policy).__name__
                legacy["config"]["policy"] = inner["policy"]
            assert policy_from_dict(legacy).to_dict() == stored


@pytest.mark.parametrize(
    "build",
    [
        lambda: ColdStart(UCB1(SPEECH_ARMS), pulls_per_arm=2 * 10**18),
        lambda: ColdStart(UCB1(SPEECH_ARMS), pulls_per_arm=MAX_COUNT + 1),
        lambda: ColdStart(UCB1(SPEECH_ARMS), pulls_per_arm=True),
        lambda: ThompsonSampling(SPEECH_ARMS, prior=(1e308, 1.0)),
        lambda: ThompsonSampling(SPEECH_ARMS, prior=(10**400, 1)),
        lambda: ThompsonSampling(SPEECH_ARMS, prior=(Fraction(10**400), 1)),
        lambda: ThompsonSampling(SPEECH_ARMS, prior=Beta(1e-5, 1.0)),
        lambda: ThompsonSampling(SPEECH_ARMS, prior={"SC": (1, 1)}),
        lambda: ThompsonSampling(SPEECH_ARMS, forgetting=10**400),
        lambda: ThompsonSampling(SPEECH_ARMS, forgetting=Fraction(10**400)),
        lambda: ThompsonSampling(SPEECH_ARMS, half_life=10**400),
        lambda: ThompsonSampling(SPEECH_ARMS, half_life=Fraction(-(10**400))),
        lambda: ThompsonSampling(SPEECH_ARMS, half_life=True),
        lambda: ThompsonSampling(SPEECH_ARMS, seed=10**400),
        lambda: ThompsonSampling(SPEECH_ARMS, discount=["all"]),  # type: ignore[arg-type]
        lambda: KLUCB(SPEECH_ARMS, c=10**400),
        lambda: KLUCB(SPEECH_ARMS, c=Fraction(10**400)),
        lambda: KLUCB(SPEECH_ARMS, c=np.bool_(True)),
        lambda: Beta(10**400, 1.0),
        lambda: Beta(Fraction(10**400), 1.0),
    ],
)
def test_bad_construction_is_a_speechbandit_error(build: Callable[[], object]) -> None:
    """Overflowing, boolean or out-of-range values are InvalidArgumentError, never a raw error."""
    with pytest.raises(InvalidArgumentError):
        build()


def test_numpy_scalars_and_fractions_are_numbers_everywhere() -> None:
    """One rule for numbers: numpy scalars and Fractions are accepted like floats and ints."""
    policy = ColdStart(
        ThompsonSampling(
            SPEECH_ARMS, prior=(np.float32(2), Fraction(3, 2)), forgetting=np.float64(0.9)
        ),
        pulls_per_arm=np.int64(2),
        seed=np.int64(3),
    )
    assert policy.pulls_per_arm == 2 and type(policy.pulls_per_arm) is int
    policy.update("SC", Fraction(2, 3))
    policy.update("SC", np.float32(1.0))
    assert KLUCB(SPEECH_ARMS, c=Fraction(1, 2)).config()["c"] == 0.5


# --------------------------------------------------------------------------- refused calls


BAD_CALLS: dict[str, Callable[[Any], object]] = {
    "reward 10**400": lambda p: p.update("SC", 10**400),
    "reward Fraction(10**400)": lambda p: p.update("SC", Fraction(10**400)),
    "reward True": lambda p: p.update("SC", True),
    "timestamp 10**400": lambda p: p.update("SC", 1.0, timestamp=10**400),
    "timestamp Fraction": lambda p: p.update("SC", 1.0, timestamp=Fraction(10**400)),
    "timestamp nan": lambda p: p.update("SC", 1.0, timestamp=float("nan")),
    "unknown arm": lambda p: p.update("XX", 1.0),
    "arm 5": lambda p: p.update(5, 1.0),
    "select allowed=5": lambda p: p.select(allowed=5),
    "select allowed=[5]": lambda p: p.select(allowed=[5]),
    "select allowed=[]": lambda p: p.select(allowed=[]),
    "propensities allowed=5": lambda p: p.propensities(allowed=5),
    "remove_arm(5)": lambda p: p.remove_arm(5),
    "remove_arm unknown": lambda p: p.remove_arm("XX"),
    "add_arm existing": lambda p: p.add_arm(SPEECH_ARMS[0]),
    "add_arm 5": lambda p: p.add_arm(5),
    "context 5": lambda p: p.select(5),
}


@pytest.mark.parametrize("call", BAD_CALLS.values(), ids=BAD_CALLS.keys())
@pytest.mark.parametrize("factory", POLICIES.values(), ids=POLICIES.keys())
def test_a_refused_call_changes_nothing(
    factory: Callable[[], Any], call: Callable[[Any], object]
) -> None:
    """Every bad call raises a speechbandit InvalidArgumentError; the stored state is unchanged."""
    policy = _played(factory)
    before = json.dumps(policy.to_dict(), sort_keys=True)
    with pytest.raises(InvalidArgumentError):
        call(policy)
    assert json.dumps(policy.to_dict(), sort_keys=True) == before


def test_cold_start_remove_arm_of_a_non_arm_is_unknown_arm() -> None:
    """ColdStart.remove_arm(5) is UnknownArmError (it used to be an AttributeError)."""
    with pytest.raises(UnknownArmError):
        ColdStart(UCB1(SPEECH_ARMS)).remove_arm(5)  # type: ignore[arg-type]


def test_an_update_past_the_largest_parameter_is_refused() -> None:
    """Evidence beyond MAX_PARAMETER is refused, not silently lost in rounding."""
    policy = ThompsonSampling(ARMS[:2], prior=(MAX_PARAMETER - 0.5, 1.0))
    before = policy.to_dict()
    with pytest.raises(InvalidArgumentError, match="above 1e\\+09"):
        policy.update("a", 1.0)
    assert policy.to_dict() == before


# --------------------------------------------------------------------------- tampered stores


def _tamper(path: list[str | int], value: object) -> Callable[[dict[str, Any]], None]:
    def apply(data: dict[str, Any]) -> None:
        target: Any = data
        for key in path[:-1]:
            target = target[key]
        if value is _DELETE:
            del target[path[-1]]
        else:
            target[path[-1]] = value

    return apply


_DELETE = object()

THOMPSON_TAMPERING = {
    "last_update NaN": _tamper(["state", "last_update"], float("nan")),
    "last_update inf": _tamper(["state", "last_update"], float("inf")),
    "last_update string": _tamper(["state", "last_update"], "now"),
    "alpha negative": _tamper(["state", "alpha", 0], -1.0),
    "alpha NaN": _tamper(["state", "alpha", 0], float("nan")),
    "alpha 1e308": _tamper(["state", "alpha", 0], 1e308),
    "alpha 10**400": _tamper(["state", "alpha", 0], 10**400),
    "alpha bool": _tamper(["state", "alpha", 0], True),
    "alpha short": _tamper(["state", "alpha"], [1.0]),
    "beta missing": _tamper(["state", "beta"], _DELETE),
    "blocks wrong length": _tamper(["state", "blocks"], [[]]),
    "block draw 2.0": _tamper(["state", "blocks", 0], [2.0]),
    "block draw string": _tamper(["state", "blocks", 0], ["x"]),
    "block_size 0": _tamper(["state", "block_size", 0], 0),
    "block_size bool": _tamper(["state", "block_size", 0], True),
    "block_size huge": _tamper(["state", "block_size", 0], 10**9),
    "logit_blocks string": _tamper(["state", "logit_blocks"], "yes"),
    "rng missing": _tamper(["state", "rng"], _DELETE),
    "rng list": _tamper(["state", "rng"], [1, 2]),
    "rng unknown generator": _tamper(["state", "rng", "bit_generator"], "Generator"),
    "rng state negative": _tamper(["state", "rng", "state", "state"], -5),
    "rng state 10**400": _tamper(["state", "rng", "state", "state"], 10**400),
    "rng state string": _tamper(["state", "rng", "state", "inc"], "x"),
    "rng has_uint32 bool": _tamper(["state", "rng", "has_uint32"], True),
    "rng state missing": _tamper(["state", "rng", "state"], _DELETE),
    "forgetting 2": _tamper(["config", "forgetting"], 2.0),
    "forgetting missing": _tamper(["config", "forgetting"], _DELETE),
    "prior short": _tamper(["config", "prior"], [[1.0, 1.0]]),
    "prior 1e308": _tamper(["config", "prior", 0], [1e308, 1.0]),
    "prior string": _tamper(["config", "prior", 0], "flat"),
    "default_prior None": _tamper(["config", "default_prior"], None),
    "discount unknown": _tamper(["config", "discount"], "some"),
    "half_life negative": _tamper(["config", "half_life"], -1.0),
    "arms not a list": _tamper(["config", "arms"], "SC"),
    "version 2": _tamper(["version"], 2),
    "policy unknown": _tamper(["policy"], "thompsonish"),
    "policy not a string": _tamper(["policy"], ["thompson"]),
    "state not a mapping": _tamper(["state"], []),
}


@pytest.mark.parametrize("tamper", THOMPSON_TAMPERING.values(), ids=THOMPSON_TAMPERING.keys())
def test_tampered_thompson_stores_are_refused(tamper: Callable[[dict[str, Any]], None]) -> None:
    """Each tampered payload is a StateFormatError at from_dict, not a failure later."""
    data = json.loads(json.dumps(_played(POLICIES["thompson-half-life"]).to_dict()))
    tamper(data)
    with pytest.raises(StateFormatError):
        policy_from_dict(data)


OTHER_TAMPERING = {
    "ucb1 count negative": ("ucb1", _tamper(["state", "counts", 0], -1.0)),
    "ucb1 count fractional": ("ucb1", _tamper(["state", "counts", 0], 1.5)),
    "ucb1 count huge": ("ucb1", _tamper(["state", "counts", 0], 1e300)),
    "ucb1 sum above count": ("ucb1", _tamper(["state", "sums", 0], 1e6)),
    "ucb1 sums short": ("ucb1", _tamper(["state", "sums"], [0.0])),
    "ucb1 rng tampered": ("ucb1", _tamper(["state", "rng", "state", "state"], -1)),
    "klucb c negative": ("klucb", _tamper(["config", "c"], -1.0)),
    "klucb c bool": ("klucb", _tamper(["config", "c"], True)),
    "klucb c missing": ("klucb", _tamper(["config", "c"], _DELETE)),
    "uniform rng missing": ("uniform", _tamper(["state", "rng"], _DELETE)),
    "cold-start pulls huge": ("cold-start", _tamper(["config", "pulls_per_arm"], 2 * 10**18)),
    "cold-start pulls bool": ("cold-start", _tamper(["config", "pulls_per_arm"], True)),
    "cold-start remaining negative": ("cold-start", _tamper(["state", "remaining", "SC"], -1)),
    "cold-start remaining above pulls": ("cold-start", _tamper(["state", "remaining", "SC"], 6)),
    "cold-start remaining bool": ("cold-start", _tamper(["state", "remaining", "SC"], True)),
    "cold-start remaining wrong arms": ("cold-start", _tamper(["state", "remaining"], {"SC": 1})),
    "cold-start inner tampered": ("cold-start", _tamper(["state", "policy", "state", "alpha"], [])),
    "cold-start inner missing": ("cold-start", _tamper(["state", "policy"], _DELETE)),
    "cold-start config mismatch": ("cold-start", _tamper(["config", "policy"], "ucb1")),
    "cold-start rng tampered": ("cold-start", _tamper(["state", "rng", "bit_generator"], 5)),
}


@pytest.mark.parametrize(("kind", "tamper"), OTHER_TAMPERING.values(), ids=OTHER_TAMPERING.keys())
def test_tampered_stores_of_every_policy_are_refused(
    kind: str, tamper: Callable[[dict[str, Any]], None]
) -> None:
    """UCB1, KL-UCB, uniform and cold-start payloads: tampering is a StateFormatError."""
    policy = POLICIES[kind]()
    if kind == "cold-start":
        policy.select()  # mid cold start
    data = json.loads(json.dumps(policy.to_dict()))
    tamper(data)
    with pytest.raises(StateFormatError):
        policy_from_dict(data)
