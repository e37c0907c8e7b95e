"""Environments: the paper's rates, drift, the logistic context model, and input checks."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from scipy import special

from speechbandit import SPEECH_ARMS, InvalidArgumentError, NamedArm, SpeechArm
from speechbandit.paper import (
    paper_chosen_rates,
    paper_counts,
    paper_effects,
    paper_tables,
)
from speechbandit.sim import (
    BernoulliEnvironment,
    ContextualEnvironment,
    DriftingEnvironment,
    Environment,
    paper_contextual_environment,
    paper_environment,
)

from .strategies import rate_maps

SHARED_TABLES = Path("/work/shared/paper/tables.json")


def test_packaged_tables_are_the_papers() -> None:
    """The packaged tables add up as the paper says (450 uniform visitors, 480 Thompson rounds)."""
    tables = paper_tables()
    if SHARED_TABLES.exists():
        assert tables == json.loads(SHARED_TABLES.read_text("utf-8"))
    for reward in ("R_u", "R_c", "R_t"):
        assert sum(n for n, _ in paper_counts(reward, "uniform").values()) == 450
        assert all(0 <= w <= n for n, w in paper_counts(reward, "thompson").values())
        assert sum(paper_chosen_rates(reward).values()) == pytest.approx(1.0, abs=0.002)
    assert sum(n for n, _ in paper_counts("R_u", "thompson").values()) == 480
    assert paper_counts("R_u", "cold_start")["FD"] == (5, 1)
    assert paper_effects("R_c") == {"NC:grp_single_T": (2.68, 1.31)}


def test_paper_tables_are_a_fresh_copy() -> None:
    """Changing the returned tables changes nothing stored."""
    tables = paper_tables()
    tables["uniform"]["R_u"]["SC"] = [0, 0]
    assert paper_counts("R_u", "uniform")["SC"] == (74, 31)


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: paper_counts("R_x"), "reward must be one of"),
        (lambda: paper_counts("R_u", "weekend"), "source must be one of"),
        (lambda: paper_chosen_rates("rating"), "reward must be one of"),
        (lambda: paper_effects(None), "reward must be one of"),
        (lambda: paper_environment("R_x"), "reward must be one of"),
        (lambda: paper_environment("R_u", "cold_start"), "source must be"),
        (lambda: paper_contextual_environment("R_u", "holiday"), "source must be"),
    ],
)
def test_paper_lookups_refuse_unknown_names(call: Any, message: str) -> None:
    """Unknown rewards and sources are refused with the valid names."""
    with pytest.raises(InvalidArgumentError, match=message):
        call()


@pytest.mark.parametrize("reward", ["R_u", "R_c", "R_t"])
@pytest.mark.parametrize("source", ["uniform", "thompson"])
def test_paper_environment_rates_are_successes_over_n(reward: str, source: str) -> None:
    """Each arm's rate is the table's successes / n, and the arms are SPEECH_ARMS."""
    env = paper_environment(reward, source)
    assert env.arms == SPEECH_ARMS
    for name, (n, wins) in paper_counts(reward, source).items():
        assert env.rates[name] == wins / n
    assert isinstance(env, Environment)


def test_bernoulli_names_become_speech_or_named_arms() -> None:
    """Paper arm names map to SPEECH_ARMS, others to NamedArm; arms pass through."""
    custom = SpeechArm("slow", "medium")
    env = BernoulliEnvironment({"SC": 0.1, "greeting": 0.2, custom: 0.3})
    assert env.arms == (SPEECH_ARMS[0], NamedArm("greeting"), custom)
    assert env.best_arm == custom
    assert env.probabilities(0, {}).tolist() == [0.1, 0.2, 0.3]
    assert env.draw_contexts(np.random.default_rng(0), 3, 4) == {}


@given(rates=rate_maps())
def test_bernoulli_best_arm_is_the_highest_rate(rates: dict[str, float]) -> None:
    """best_arm is the first arm of highest rate; mean_rates are the rates."""
    env = BernoulliEnvironment(rates)
    values = list(rates.values())
    assert env.best_arm.name == list(rates)[values.index(max(values))]
    assert env.mean_rates(10).tolist() == values


@pytest.mark.parametrize(
    ("rates", "message"),
    [
        ({}, "non-empty mapping"),
        ([("SC", 0.5)], "non-empty mapping"),
        ({"SC": float("nan")}, "rate of SC"),
        ({"SC": 1.5}, "rate of SC"),
        ({"SC": -0.1}, "rate of SC"),
        ({"SC": "0.5"}, "must be a number"),
        ({"SC": True}, "must be a number"),
        ({"SC": 0.5, SPEECH_ARMS[0]: 0.4}, "two arms are named"),
        ({3: 0.5}, "neither an arm nor an arm name"),
    ],
)
def test_bernoulli_refuses_bad_rates(rates: Any, message: str) -> None:
    """Empty, non-numeric, NaN, out-of-range rates and duplicate names are refused."""
    with pytest.raises(InvalidArgumentError, match=message):
        BernoulliEnvironment(rates)


def test_drift_switches_or_moves_linearly() -> None:
    """An abrupt switch changes at `start`; a drift moves linearly over `duration` rounds."""
    before, after = {"a": 0.8, "b": 0.2}, {"a": 0.2, "b": 0.6}
    switch = DriftingEnvironment(before, after, start=5)
    assert [switch.rates_at(t)["a"] for t in (0, 4, 5, 100)] == [0.8, 0.8, 0.2, 0.2]
    drift = DriftingEnvironment(before, after, start=10, duration=3)
    values = [drift.rates_at(t)["a"] for t in range(9, 15)]
    assert values == pytest.approx([0.8, 0.65, 0.5, 0.35, 0.2, 0.2])
    assert drift.mean_rates(20)[0] == pytest.approx(
        np.mean([drift.rates_at(t)["a"] for t in range(20)])
    )
    assert switch.start == 5 and drift.duration == 3


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"after": {"b": 0.1, "a": 0.2}}, "same arms in the same order"),
        ({"after": {"a": 0.1}}, "same arms"),
        ({"start": -1}, "start"),
        ({"start": 1.5}, "start"),
        ({"duration": -2}, "duration"),
        ({"after": {"a": 2.0, "b": 0.1}}, "rate of a"),
    ],
)
def test_drift_refuses_bad_arguments(kwargs: dict[str, Any], message: str) -> None:
    """Mismatched arms, negative or fractional rounds and bad rates are refused."""
    arguments: dict[str, Any] = {"after": {"a": 0.2, "b": 0.4}, "start": 3}
    arguments.update(kwargs)
    with pytest.raises(InvalidArgumentError, match=message):
        DriftingEnvironment({"a": 0.5, "b": 0.5}, **arguments)


MIX = {
    "crowd": {False: 0.7, True: 0.3},
    "motivation": {"function": 0.5, "education": 0.5},
}


def _contextual() -> ContextualEnvironment:
    return ContextualEnvironment(
        {"SC": -0.5, "ND": 0.25},
        {"crowd": 0.3, "ND:crowd": -1.5, "SC:motivation=education": 1.0},
        mix=MIX,
    )


def test_contextual_probability_is_the_logistic_model() -> None:
    """P(success) = expit(intercept + main effects + arm effects) for each context."""
    env = _contextual()
    context = {"crowd": True, "motivation": "education"}
    assert env.probability("SC", context) == pytest.approx(special.expit(-0.5 + 0.3 + 1.0))
    assert env.probability("ND", context) == pytest.approx(special.expit(0.25 + 0.3 - 1.5))
    assert env.probability("ND", {"crowd": False, "motivation": "function"}) == pytest.approx(
        special.expit(0.25)
    )
    rng = np.random.default_rng(1)
    contexts = env.draw_contexts(rng, 4, 3)
    batch = env.probabilities(2, {f: levels[:, 2] for f, levels in contexts.items()})
    for r in range(4):
        seen = env.context_at(contexts, r, 2)
        assert batch[r].tolist() == pytest.approx([env.probability(a, seen) for a in ("SC", "ND")])


def test_contexts_follow_the_mix_and_mean_rates_are_exact() -> None:
    """Drawn contexts have the mix's shares; mean_rates is the mix-weighted average."""
    env = _contextual()
    contexts = env.draw_contexts(np.random.default_rng(2), 200, 100)
    assert contexts["crowd"].mean() == pytest.approx(0.3, abs=0.01)
    assert contexts["motivation"].mean() == pytest.approx(0.5, abs=0.01)
    expected = sum(
        pc * pm * env.probability("ND", {"crowd": crowd, "motivation": m})
        for crowd, pc in MIX["crowd"].items()
        for m, pm in MIX["motivation"].items()
    )
    assert env.mean_rates(1)[1] == pytest.approx(expected, rel=1e-12)
    assert env.rates["ND"] == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("effects", "mix", "message"),
    [
        ({"XX:crowd": 1.0}, MIX, "names arm 'XX'"),
        ({"weather": 1.0}, MIX, "names feature 'weather'"),
        ({"motivation": 1.0}, MIX, "not a yes/no feature"),
        ({"motivation=curiosity": 1.0}, MIX, "not 'curiosity'"),
        ({"crowd": float("inf")}, MIX, "effect 'crowd'"),
        ({"": 1.0}, MIX, "effect term"),
        ({}, {"crowd": {False: 0.5, True: 0.6}}, "sum to 1"),
        ({}, {"crowd": {False: -0.5, True: 1.5}}, "share of crowd"),
        ({}, {"a:b": {"x": 1.0}}, "without ':'"),
        ({}, {"crowd": {}}, "map levels to shares"),
        ({}, {}, "mix must map"),
    ],
)
def test_contextual_refuses_bad_terms_and_mixes(
    effects: dict[str, float], mix: Any, message: str
) -> None:
    """Unknown arms, features and levels, bad numbers and bad mixes are refused by name."""
    with pytest.raises(InvalidArgumentError, match=message):
        ContextualEnvironment({"SC": 0.0, "ND": 0.0}, effects, mix=mix)


def test_contextual_probability_refuses_bad_contexts() -> None:
    """A context must give every feature a known level, and the arm must exist."""
    env = _contextual()
    with pytest.raises(InvalidArgumentError, match="exactly the features"):
        env.probability("SC", {"crowd": True})
    with pytest.raises(InvalidArgumentError, match="is not a level"):
        env.probability("SC", {"crowd": 1, "motivation": "function"})
    with pytest.raises(InvalidArgumentError, match="not an arm"):
        env.probability("FD", {"crowd": True, "motivation": "function"})


@pytest.mark.parametrize("reward", ["R_u", "R_c", "R_t"])
def test_paper_contextual_environment_keeps_the_papers_rates(reward: str) -> None:
    """Its significant effects are the paper's, and its mix-averaged rates the table's."""
    env = paper_contextual_environment(reward)
    assert len(env.effects) == len(paper_effects(reward))
    target = paper_environment(reward).rates
    for name, rate in env.rates.items():
        assert rate == pytest.approx(target[name], abs=1e-9)
    if reward == "R_t":
        assert env.effects["ND:crowd"] == -1.73
        crowd = {"crowd": True, "group": "group", "ask_direction": False, "motivation": "function"}
        quiet = dict(crowd, crowd=False)
        assert env.probability("ND", crowd) < env.probability("ND", quiet)
    assert math.isfinite(sum(env.intercepts.values()))
