"""A fleet in the simulator: visitors split between robots that share a posterior or not."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

from speechbandit import Arm, InvalidArgumentError, ThompsonSampling
from speechbandit.sim import paper_environment, simulate

ENV = paper_environment("R_u")


def factory(arms: Sequence[Arm], seed: int) -> ThompsonSampling:
    return ThompsonSampling(arms, seed=seed)


@pytest.mark.parametrize("policy", ["thompson", "ucb1", factory])
def test_separate_robots_each_do_their_own_cold_start(policy: object) -> None:
    """Robot j meets visitors j, j + N, ...; its first K x n visitors are its cold start."""
    result = simulate(
        policy, ENV, rounds=40, pulls_per_arm=2, replications=6, robots=3, shared=False, seed=5
    )
    assert result.chosen.shape == (6, 52)
    for robot in range(3):
        own = result.chosen[:, robot::3][:, :12]
        for arm in range(6):
            assert ((own == arm).sum(axis=1) == 2).all()
    assert result.cold_rounds[:36].all() and not result.cold_rounds[36:].any()
    assert result.robots == 3 and not result.shared
    assert result.alpha is None
    with pytest.raises(InvalidArgumentError, match="separate posteriors"):
        result.posteriors(0)


def test_robots_sharing_one_posterior_are_one_learner() -> None:
    """shared=True: the fleet is one policy; the robot count changes nothing."""
    one = simulate("thompson", ENV, rounds=60, replications=20, seed=8)
    fleet = simulate("thompson", ENV, rounds=60, replications=20, seed=8, robots=4, shared=True)
    np.testing.assert_array_equal(one.chosen, fleet.chosen)
    assert fleet.robots == 4 and fleet.summary()["robots"] == 4


def _robot_found_best(result: object, robots: int, visitors: int) -> float:
    """Share of (replication, robot) whose most-played arm after the fleet's first
    ``visitors`` visitors is the true best arm: what that robot would now say."""
    chosen = result.chosen[:, :visitors]  # type: ignore[attr-defined]
    best = ENV.arms.index(ENV.best_arm)
    found = []
    for robot in range(robots):
        own = chosen[:, robot::robots]
        counts = np.stack([(own == arm).sum(axis=1) for arm in range(6)], axis=1)
        found.append(counts.argmax(axis=1) == best)
    return float(np.mean(found))


def test_sharing_finds_the_best_arm_with_fewer_visitors() -> None:
    """Four robots on one posterior find FC after fewer of the fleet's visitors than four alone.

    Seeded, with a wide margin: by 240 visitors the sharing fleet's robots name the best
    arm more often than the separate robots do after all 480, and their regret is far lower.
    """
    options = {"rounds": 450, "replications": 600, "seed": 12, "robots": 4}
    shared = simulate("thompson", ENV, shared=True, **options)
    separate = simulate("thompson", ENV, shared=False, **options)
    assert _robot_found_best(shared, 4, 240) > _robot_found_best(separate, 4, 480)
    assert shared.mean_regret < 0.8 * separate.mean_regret


def test_a_cold_start_per_robot_around_one_posterior() -> None:
    """cold_start_per_robot=True: each robot pulls every arm itself, the posterior is shared."""
    pulls, robots = 2, 3
    result = simulate(
        "thompson",
        ENV,
        rounds=30,
        pulls_per_arm=pulls,
        replications=20,
        seed=4,
        robots=robots,
        cold_start_per_robot=True,
    )
    cold = pulls * 6 * robots  # each robot's own first 12 visitors
    for robot in range(robots):
        own = result.chosen[:, robot:cold:robots]
        for arm in range(6):
            assert ((own == arm).sum(axis=1) == pulls).all()
    one = simulate("thompson", ENV, rounds=30, pulls_per_arm=pulls, replications=20, seed=4)
    first = one.chosen[:, : pulls * 6]
    assert all(((first == arm).sum(axis=1) == pulls).all() for arm in range(6))
    with pytest.raises(InvalidArgumentError, match="named policies"):
        simulate(
            lambda arms, seed: ThompsonSampling(arms, seed=seed),
            ENV,
            rounds=5,
            replications=2,
            robots=2,
            cold_start_per_robot=True,
        )
