"""UCB1 and KL-UCB: untried arms first, ties at random, the indices themselves."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import KLUCB, SPEECH_ARMS, UCB1, InvalidArgumentError
from speechbandit.policies.klucb import bernoulli_kl, klucb_index


@pytest.mark.parametrize("cls", [UCB1, KLUCB])
def test_untried_arms_first_in_random_order(cls: type[UCB1]) -> None:
    """Every arm is played once before any is played twice, in a seed-dependent order."""
    orders = set()
    for seed in range(5):
        policy = cls(SPEECH_ARMS, seed=seed)
        order = []
        for _ in range(6):
            arm = policy.select()
            order.append(arm.name)
            policy.update(arm, 1.0)
        assert sorted(order) == sorted(a.name for a in SPEECH_ARMS)
        orders.add(tuple(order))
    assert len(orders) > 1


@pytest.mark.parametrize("cls", [UCB1, KLUCB])
def test_ties_are_shared_and_broken_at_random(cls: type[UCB1]) -> None:
    """Tied leaders share the propensity and are each chosen about equally often."""
    policy = cls(SPEECH_ARMS[:2], seed=1)
    policy.update("SC", 0.5)
    policy.update("SD", 0.5)
    assert policy.propensities() == {"SC": 0.5, "SD": 0.5}
    counts = Counter(policy.select().name for _ in range(2000))
    assert 850 < counts["SC"] < 1150


def test_ucb1_index_formula() -> None:
    """UCB1 plays the arm of highest mean + sqrt(2 ln t / n)."""
    policy = UCB1(SPEECH_ARMS[:2], seed=0)
    for r in (1, 1, 1, 0):
        policy.update("SC", r)
    policy.update("SD", 0.5)
    t = 5
    sc = 0.75 + math.sqrt(2 * math.log(t) / 4)
    sd = 0.5 + math.sqrt(2 * math.log(t) / 1)
    assert policy.select().name == ("SC" if sc > sd else "SD")
    assert policy.mean("SC") == 0.75 and policy.count("SD") == 1


@given(
    mean=st.floats(0.0, 1.0),
    count=st.integers(1, 10_000),
    total=st.integers(1, 100_000),
)
def test_klucb_index_is_the_kl_ball_edge(mean: float, count: int, total: int) -> None:
    """The KL-UCB index q satisfies n kl(p, q) <= ln t, and no larger q (up to 1e-9) does."""
    q = float(klucb_index(np.array([mean]), np.array([float(count)]), float(max(total, count)))[0])
    budget = math.log(max(total, count))
    assert mean - 1e-12 <= q <= 1.0
    assert count * float(bernoulli_kl(mean, q)) <= budget + 1e-9
    if q < 1 - 1e-9:
        assert count * float(bernoulli_kl(mean, q + 1e-9)) > budget - 1e-6


def test_klucb_rejects_bad_c() -> None:
    """The exploration constant must be a finite number >= 0."""
    for c in (-1.0, float("nan"), "3"):
        with pytest.raises(InvalidArgumentError):
            KLUCB(SPEECH_ARMS, c=c)  # type: ignore[arg-type]
