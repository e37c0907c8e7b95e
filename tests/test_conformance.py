"""Behaviour every policy shares: one suite over every policy class."""

from __future__ import annotations

import copy
import json
import math
import pickle
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings

from speechbandit import (
    SPEECH_ARMS,
    InvalidArgumentError,
    InvalidRewardError,
    NamedArm,
    Policy,
    StateFormatError,
    UnknownArmError,
    policy_from_dict,
)

from .policies import FACTORIES, Factory
from .strategies import bad_rewards

pytestmark = pytest.mark.parametrize("factory", FACTORIES.values(), ids=FACTORIES.keys())

# A fixed reward rule, so that sequences depend on the policy alone.
RATES = {"SC": 0.2, "SD": 0.3, "NC": 0.6, "ND": 0.7, "FC": 0.4, "FD": 0.5}


def play(policy: Any, rounds: int, seed: int = 0, **select: Any) -> list[str]:
    """Run select/update rounds with seeded Bernoulli rewards; the names chosen."""
    rng = np.random.default_rng(seed)
    names = []
    for _ in range(rounds):
        arm = policy.select(**select)
        names.append(arm.name)
        policy.update(arm, float(rng.random() < RATES.get(arm.name, 0.5)))
    return names


def test_is_a_policy(factory: Factory) -> None:
    """Every policy satisfies the Policy protocol and exposes its arms."""
    policy = factory(SPEECH_ARMS, 0)
    assert isinstance(policy, Policy)
    assert policy.arms == SPEECH_ARMS


def test_select_returns_an_arm_of_the_set_and_of_allowed(factory: Factory) -> None:
    """select only returns the policy's arms, and only allowed ones when restricted."""
    policy = factory(SPEECH_ARMS, 1)
    assert set(play(policy, 60)) <= {a.name for a in SPEECH_ARMS}
    allowed = ["SC", SPEECH_ARMS[3]]
    assert set(play(policy, 40, allowed=allowed)) <= {"SC", "ND"}
    assert set(play(policy, 10, allowed={"FD"})) == {"FD"}


def test_same_seed_same_sequence(factory: Factory) -> None:
    """Two policies built with one seed make the same choices."""
    assert play(factory(SPEECH_ARMS, 7), 80) == play(factory(SPEECH_ARMS, 7), 80)


@pytest.mark.parametrize("allowed", [[], set(), ["XX"], [NamedArm("SC")], "SC", 3])
def test_bad_allowed_is_an_error(factory: Factory, allowed: Any) -> None:
    """An empty, foreign or non-collection ``allowed`` is an error in select and propensities."""
    policy = factory(SPEECH_ARMS, 0)
    before = json.dumps(policy.to_dict())
    foreign = isinstance(allowed, list) and bool(allowed)
    error = UnknownArmError if foreign else InvalidArgumentError
    with pytest.raises(error):
        policy.select(allowed=allowed)
    with pytest.raises(error):
        policy.propensities(allowed=allowed)
    assert json.dumps(policy.to_dict()) == before


def test_bad_context_is_an_error(factory: Factory) -> None:
    """A context that is not a mapping is rejected."""
    with pytest.raises(InvalidArgumentError):
        factory(SPEECH_ARMS, 0).select(["crowd"])


@settings(max_examples=25)
@given(reward=bad_rewards)
def test_bad_reward_is_an_error_and_changes_nothing(factory: Factory, reward: Any) -> None:
    """NaN, infinities, values outside [0, 1] and non-numbers raise and leave the state as is."""
    policy = factory(SPEECH_ARMS, 3)
    play(policy, 5)
    before = json.dumps(policy.to_dict())
    with pytest.raises(InvalidRewardError):
        policy.update(SPEECH_ARMS[0], reward)
    assert json.dumps(policy.to_dict()) == before


@pytest.mark.parametrize("arm", ["XX", NamedArm("SC"), 3, None])
def test_unknown_arm_update_is_an_error_and_changes_nothing(factory: Factory, arm: Any) -> None:
    """Updating an arm the policy lacks raises UnknownArmError and changes nothing."""
    policy = factory(SPEECH_ARMS, 3)
    before = json.dumps(policy.to_dict())
    with pytest.raises(UnknownArmError):
        policy.update(arm, 1.0)
    assert json.dumps(policy.to_dict()) == before


def test_arms_can_be_updated_by_name(factory: Factory) -> None:
    """update accepts an arm name as well as the arm."""
    by_arm, by_name = factory(SPEECH_ARMS, 2), factory(SPEECH_ARMS, 2)
    by_arm.update(SPEECH_ARMS[2], 1.0)
    by_name.update("NC", 1.0)
    first, second = by_arm.to_dict(), by_name.to_dict()
    for stored in (first, second):
        stored["state"].pop("last_update", None)  # the wall-clock time of the update
    assert first == second


def test_add_and_remove_arms(factory: Factory) -> None:
    """An added arm can be chosen; a removed one never is; bad additions and removals raise."""
    policy = factory(SPEECH_ARMS, 4)
    play(policy, 30)
    newcomer = NamedArm("whisper")
    policy.add_arm(newcomer)
    assert policy.arms[-1] == newcomer
    assert "whisper" in play(policy, 200, seed=1)
    assert play(policy, 5, allowed=["whisper"]) == ["whisper"] * 5
    policy.remove_arm("SC")
    assert "SC" not in {a.name for a in policy.arms}
    assert "SC" not in play(policy, 100, seed=2)
    with pytest.raises(InvalidArgumentError):
        policy.add_arm(NamedArm("ND"))
    with pytest.raises(UnknownArmError):
        policy.remove_arm("SC")
    for arm in list(policy.arms)[1:]:
        policy.remove_arm(arm)
    with pytest.raises(InvalidArgumentError):
        policy.remove_arm(policy.arms[0])


def test_dict_round_trip_continues_exactly(factory: Factory) -> None:
    """to_dict is JSON-ready and from_dict rebuilds a policy that makes the same future choices."""
    policy = factory(SPEECH_ARMS, 5)
    play(policy, 37)
    stored = json.loads(json.dumps(policy.to_dict()))
    assert stored["version"] == 1
    clone = type(policy).from_dict(stored)
    generic = policy_from_dict(stored)
    assert clone.to_dict() == policy.to_dict() == generic.to_dict()
    future = play(policy, 60, seed=9)
    assert play(clone, 60, seed=9) == future
    assert play(generic, 60, seed=9) == future


def test_pickle_and_copy_continue_exactly(factory: Factory) -> None:
    """A pickled or deep-copied policy makes the same future choices."""
    policy = factory(SPEECH_ARMS, 6)
    play(policy, 21)
    clones = [pickle.loads(pickle.dumps(policy)), copy.deepcopy(policy)]
    future = play(policy, 50, seed=3)
    for clone in clones:
        assert play(clone, 50, seed=3) == future


def test_malformed_dict_is_a_clear_error(factory: Factory) -> None:
    """A stored policy of another version, class or shape raises StateFormatError."""
    policy = factory(SPEECH_ARMS, 0)
    good = policy.to_dict()
    cls = type(policy)
    variants = [
        {**good, "version": 99},
        {**good, "format": "pickle"},
        {**good, "policy": "Nope"},
        {**good, "state": None},
        {**good, "config": {**good["config"], "arms": "SC"}},
        {**good, "state": {**good["state"], "rng": {"bit_generator": "Nope"}}},
        [],
    ]
    for bad in variants:
        with pytest.raises(StateFormatError):
            cls.from_dict(bad)
        with pytest.raises(StateFormatError):
            policy_from_dict(bad)


def test_propensities_sum_to_one_and_match_frequencies(factory: Factory) -> None:
    """propensities cover every arm, sum to 1, are 0 outside allowed and match select's shares."""
    policy = factory(SPEECH_ARMS, 8)
    play(policy, 40)
    for allowed in (None, ["SD", "ND", "FD"]):
        shares = policy.propensities(allowed=allowed)
        assert set(shares) == {a.name for a in SPEECH_ARMS}
        assert math.isclose(sum(shares.values()), 1.0, abs_tol=1e-9)
        if allowed is not None:
            assert all(shares[a.name] == 0.0 for a in SPEECH_ARMS if a.name not in allowed)
        # Without updates every select is a fresh draw from the same state
        # (the cold start is over after 40 rounds).
        draws = 4000
        counts = Counter(policy.select(allowed=allowed).name for _ in range(draws))
        for name, share in shares.items():
            standard_error = math.sqrt(max(share * (1 - share), 1e-4) / draws)
            assert abs(counts[name] / draws - share) < 6 * standard_error, name


def test_update_takes_a_timestamp(factory: Factory) -> None:
    """Every policy accepts update(..., timestamp=) (seconds or an aware datetime) and checks it."""
    from datetime import UTC, datetime

    policy = factory(SPEECH_ARMS, 0)
    policy.update("SC", 1.0, timestamp=1_700_000_000.0)
    policy.update("SD", 0.0, timestamp=datetime(2026, 1, 1, tzinfo=UTC))
    before = json.dumps(policy.to_dict())
    with pytest.raises(InvalidArgumentError):
        policy.update("SC", 1.0, timestamp=datetime(2026, 1, 1))
    with pytest.raises(InvalidArgumentError):
        policy.update("SC", 1.0, timestamp="noon")
    assert json.dumps(policy.to_dict()) == before
