"""The cold start: n pulls per arm, in a random order, then the wrapped policy."""

from __future__ import annotations

import json
from collections import Counter

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import (
    SPEECH_ARMS,
    UCB1,
    ColdStart,
    InvalidArgumentError,
    NamedArm,
    ThompsonSampling,
    Uniform,
)


@given(pulls=st.integers(0, 6), seed=st.integers(0, 2**32 - 1))
def test_exactly_n_pulls_per_arm_then_hand_over(pulls: int, seed: int) -> None:
    """The first K x n selections give each arm exactly n pulls, rewards or not."""
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=seed), pulls_per_arm=pulls, seed=seed)
    first = [policy.select() for _ in range(len(SPEECH_ARMS) * pulls)]
    assert Counter(first) == {arm: pulls for arm in SPEECH_ARMS} if pulls else first == []
    assert not policy.in_cold_start and not policy.is_cold_start()


def test_propensity_is_remaining_over_total() -> None:
    """A cold-start pull's propensity is remaining_a / remaining_total."""
    policy = ColdStart(Uniform(SPEECH_ARMS, seed=0), pulls_per_arm=3, seed=4)
    assert policy.propensities()["SC"] == pytest.approx(3 / 18)
    chosen = policy.select()
    shares = policy.propensities()
    assert shares[chosen.name] == pytest.approx(2 / 17)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert policy.propensities(allowed=[chosen, "FD"])[chosen.name] == pytest.approx(2 / 5)


def test_order_is_weighted_by_pulls_left() -> None:
    """The first pull is uniform over the arms; each arm's first pull is spread out."""
    firsts = Counter(
        ColdStart(Uniform(SPEECH_ARMS), pulls_per_arm=5, seed=s).select().name for s in range(3000)
    )
    for name in ("SC", "SD", "NC", "ND", "FC", "FD"):
        assert abs(firsts[name] / 3000 - 1 / 6) < 0.04


def test_rewards_seed_the_wrapped_posteriors() -> None:
    """Cold-start rewards go to the wrapped policy, whose posterior passes through."""
    inner = ThompsonSampling(SPEECH_ARMS, seed=1)
    policy = ColdStart(inner, pulls_per_arm=1, seed=1)
    for _ in range(6):
        arm = policy.select()
        policy.update(arm, 1.0 if arm.name == "ND" else 0.0)
    assert policy.posterior("ND").alpha == 2.0 and inner.posterior("SC").beta == 2.0


def test_missing_rewards_do_not_stall_the_allocation() -> None:
    """Allocation counts pulls: with no reward at all the cold start still ends after K x n."""
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=2, seed=2)
    for _ in range(12):
        policy.select()
    assert not policy.in_cold_start


def test_allowed_restricts_cold_start_pulls_and_falls_through() -> None:
    """Allowed arms with pulls left are pulled; if none has any, the wrapped policy chooses."""
    policy = ColdStart(UCB1(SPEECH_ARMS, seed=0), pulls_per_arm=1, seed=3)
    assert policy.is_cold_start(allowed=["SC"])
    assert policy.select(allowed=["SC"]).name == "SC"
    assert not policy.is_cold_start(allowed=["SC"])
    assert policy.select(allowed=["SC"]).name == "SC"  # UCB1's choice, not a cold-start pull
    assert policy.remaining()["SD"] == 1


def test_added_arm_gets_its_pulls_and_removed_arm_loses_them() -> None:
    """An arm added later gets n cold-start pulls; a removed arm's pulls go with it."""
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=5), pulls_per_arm=2, seed=5)
    for _ in range(12):
        policy.select()
    policy.add_arm(NamedArm("whisper"), prior=(2, 2))
    assert policy.posterior("whisper").alpha == 2
    assert [policy.select().name for _ in range(2)] == ["whisper", "whisper"]
    policy.remove_arm("SC")
    assert "SC" not in policy.remaining()


def test_rejects_bad_configuration() -> None:
    """A non-policy or a negative or fractional pull count is an error."""
    for pulls in (-1, 1.5, True, "5"):
        with pytest.raises(InvalidArgumentError):
            ColdStart(Uniform(SPEECH_ARMS), pulls_per_arm=pulls)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        ColdStart(SPEECH_ARMS)  # type: ignore[arg-type]


def test_round_trip_mid_cold_start() -> None:
    """A cold start stored half-way resumes with the same remaining pulls and order."""
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=6), pulls_per_arm=5, seed=6)
    for _ in range(13):
        policy.update(policy.select(), 1.0)
    clone = ColdStart.from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.remaining() == policy.remaining()
    assert [clone.select() for _ in range(30)] == [policy.select() for _ in range(30)]
