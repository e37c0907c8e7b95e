"""Every policy class, as factories ``(arms, seed) -> policy``, for conformance tests.

A new policy is tested by being added here.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from speechbandit import KLUCB, UCB1, Arm, ColdStart, ThompsonSampling, Uniform

Factory = Callable[[Sequence[Arm], int], Any]

FACTORIES: dict[str, Factory] = {
    "thompson": lambda arms, seed: ThompsonSampling(arms, seed=seed),
    "thompson-forgetting": lambda arms, seed: ThompsonSampling(arms, forgetting=0.9, seed=seed),
    "thompson-discounted": lambda arms, seed: ThompsonSampling(
        arms, prior=(2.0, 3.0), forgetting=0.95, discount="all", seed=seed
    ),
    # So long a half-life that the wall-clock gaps between updates in a test
    # decay nothing (keep == 1.0 exactly): runs stay bit-for-bit repeatable.
    # tests/test_thompson.py tests the decay itself with explicit timestamps.
    "thompson-half-life": lambda arms, seed: ThompsonSampling(arms, half_life=1e20, seed=seed),
    "cold-start": lambda arms, seed: ColdStart(
        ThompsonSampling(arms, seed=seed), pulls_per_arm=2, seed=seed + 1
    ),
    "ucb1": lambda arms, seed: UCB1(arms, seed=seed),
    "klucb": lambda arms, seed: KLUCB(arms, seed=seed),
    "uniform": lambda arms, seed: Uniform(arms, seed=seed),
}
