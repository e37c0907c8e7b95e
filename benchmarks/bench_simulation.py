"""Simulation throughput in decisions per second, one core and two.

The vectorized runner against numpy's own bulk ``Generator.beta`` for the same draws
(the limit: every Thompson decision needs one Beta draw per arm), and against
one-at-a-time simulation loops with river and MABWiser.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt

from _common import ARM_NAMES, ENVIRONMENT, RATES, row
from speechbandit import ThompsonSampling
from speechbandit.sim import SimulationResult, simulate

SECTION = "simulation throughput (R_u, 5 x 6 cold start + 450 rounds)"
REPLICATIONS = 2000
ROUNDS = 450
COLD_START = 5


def _posterior_path(result: SimulationResult) -> tuple[npt.NDArray[np.float64], ...]:
    """The exact Beta parameters the runner drew from in every bandit round, shape (R, T, K)."""
    k = len(result.arms)
    one_hot = result.chosen[:, :, None] == np.arange(k)
    wins = np.cumsum(one_hot * result.rewards[:, :, None], axis=1)
    pulls = np.cumsum(one_hot, axis=1)
    # Round t draws from the posterior after rounds 0 .. t - 1.
    cold = result.cold_start * k
    alpha = 1.0 + wins[:, cold - 1 : -1, :]
    beta = 1.0 + (pulls - wins)[:, cold - 1 : -1, :]
    return np.ascontiguousarray(alpha), np.ascontiguousarray(beta)


def _bulk_seconds(alpha: npt.NDArray[np.float64], beta: npt.NDArray[np.float64]) -> float:
    """Seconds numpy takes to draw Beta(alpha, beta) for all of them, in bulk slabs."""
    rng = np.random.default_rng(5)
    start = time.perf_counter()
    step = max(1, 1_000_000 // (alpha.shape[0] * alpha.shape[2]))
    for t in range(0, alpha.shape[1], step):
        rng.beta(alpha[:, t : t + step], beta[:, t : t + step])
    return time.perf_counter() - start


def _pid(pause: float) -> int:
    time.sleep(pause)
    return os.getpid()


def _two_core_bulk_seconds(alpha: npt.NDArray[np.float64], beta: npt.NDArray[np.float64]) -> float:
    """Half the draws on each of two processes at once: the slower one's time."""
    half = alpha.shape[0] // 2
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=context) as pool:
        for _ in range(5):  # both workers up before timing
            if len(set(pool.map(_pid, [0.05, 0.05]))) == 2:
                break
        halves = pool.map(_bulk_seconds, [alpha[:half], alpha[half:]], [beta[:half], beta[half:]])
        return max(halves)


def river_loop_dps(replications: int) -> float:
    from river import bandit, proba

    rng = np.random.default_rng(3)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    decisions = 0
    start = time.perf_counter()
    for r in range(replications):
        policy = bandit.ThompsonSampling(reward_obj=proba.Beta(), seed=r)
        order = rng.permutation(np.repeat(np.arange(6), COLD_START)).tolist()
        u = rng.random(len(order) + ROUNDS).tolist()
        for t, i in enumerate(order):
            policy.update(ARM_NAMES[i], u[t] < RATES[i])
        for t in range(len(order), len(u)):
            arm = policy.pull(ARM_NAMES)
            policy.update(arm, u[t] < rates[arm])
        decisions += len(u)
    return decisions / (time.perf_counter() - start)


def mabwiser_loop_dps(replications: int) -> float:
    from mabwiser.mab import MAB, LearningPolicy

    rng = np.random.default_rng(3)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    decisions = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = time.perf_counter()
        for r in range(replications):
            mab = MAB(ARM_NAMES, LearningPolicy.ThompsonSampling(), seed=r)
            order = rng.permutation(np.repeat(np.arange(6), COLD_START)).tolist()
            u = rng.random(len(order) + ROUNDS).tolist()
            mab.fit(
                [ARM_NAMES[i] for i in order], [int(u[t] < RATES[i]) for t, i in enumerate(order)]
            )
            for t in range(len(order), len(u)):
                arm = mab.predict()
                mab.partial_fit([arm], [int(u[t] < rates[arm])])
            decisions += len(u)
        return decisions / (time.perf_counter() - start)


def thompson_factory(arms: Any, seed: int) -> ThompsonSampling:
    return ThompsonSampling(arms, seed=seed)


def _runner_and_limit(
    replications: int, workers: int, repeats: int
) -> tuple[SimulationResult, float]:
    """The runner's best time and numpy's best bulk time for the same draws, interleaved.

    Alternating the two keeps a burst of load from other processes from
    favouring one side; the same seed makes every repeat draw the same path.
    """
    best: SimulationResult | None = None
    bulk = np.inf
    path: tuple[npt.NDArray[np.float64], ...] | None = None
    for _ in range(repeats):
        result = simulate(
            "thompson",
            ENVIRONMENT,
            rounds=ROUNDS,
            cold_start=COLD_START,
            replications=replications,
            seed=1,
            workers=workers,
        )
        if best is None or result.seconds < best.seconds:
            best = result
        if path is None:
            path = _posterior_path(result)
        alpha, beta = path
        seconds = (
            _bulk_seconds(alpha, beta) if workers == 1 else _two_core_bulk_seconds(alpha, beta)
        )
        bulk = min(bulk, seconds)
    assert best is not None
    return best, best.decisions / bulk


def run() -> list[dict[str, Any]]:
    cli, cli_limit = _runner_and_limit(1000, 1, 3)
    # 2000 replications: two chunks of 1000, one per worker on two cores.
    one, limit_one = _runner_and_limit(REPLICATIONS, 1, 3)
    two, limit_two = _runner_and_limit(REPLICATIONS, 2, 2)
    draws = REPLICATIONS * ROUNDS * len(ENVIRONMENT.arms)
    river = max(river_loop_dps(20) for _ in range(2))
    mabwiser = mabwiser_loop_dps(2)
    factory = simulate(
        thompson_factory, ENVIRONMENT, rounds=ROUNDS, replications=40, seed=1
    ).decisions_per_second
    dps = "decisions/s"
    return [
        row(
            SECTION,
            "vectorized runner, 1 core",
            one.decisions_per_second,
            dps,
            ratio=one.decisions_per_second / limit_one,
            target=">= 90% of bulk beta",
            met=one.decisions_per_second / limit_one >= 0.9,
            note=f"ratio = runner / numpy bulk beta ({draws:,} draws)",
        ),
        row(SECTION, "numpy bulk Generator.beta, 1 core", limit_one, dps, note="the limit"),
        row(
            SECTION,
            "vectorized runner, 1 core, 1000 replications",
            cli.decisions_per_second,
            dps,
            ratio=cli.decisions_per_second / cli_limit,
            target=">= 90% of bulk beta",
            met=cli.decisions_per_second / cli_limit >= 0.9,
            note="the CLI's run: 2 chunks of 500; ratio against its own bulk limit",
        ),
        row(
            SECTION,
            "vectorized runner, 2 cores",
            two.decisions_per_second,
            dps,
            ratio=two.decisions_per_second / limit_two,
            target=">= 90% of bulk beta",
            met=two.decisions_per_second / limit_two >= 0.9,
            note="ratio = runner / numpy bulk beta on 2 processes",
        ),
        row(SECTION, "numpy bulk Generator.beta, 2 cores", limit_two, dps, note="the limit"),
        row(
            SECTION,
            "river loop, 1 core",
            river,
            dps,
            ratio=one.decisions_per_second / river,
            target=">= 30x",
            met=one.decisions_per_second / river >= 30,
            note="ratio = runner 1 core / river",
        ),
        row(
            SECTION,
            "MABWiser loop, 1 core",
            mabwiser,
            dps,
            ratio=one.decisions_per_second / mabwiser,
            target=">= 30x",
            met=one.decisions_per_second / mabwiser >= 30,
            note="ratio = runner 1 core / MABWiser",
        ),
        row(
            SECTION,
            "2 cores: runner / (2 x river loop)",
            two.decisions_per_second / (2 * river),
            "x",
            ratio=two.decisions_per_second / (2 * river),
            target=">= 30x",
            met=two.decisions_per_second / (2 * river) >= 30,
            note="peers credited with perfect 2-core scaling",
        ),
        row(
            SECTION,
            "2 cores: runner / (2 x MABWiser loop)",
            two.decisions_per_second / (2 * mabwiser),
            "x",
            ratio=two.decisions_per_second / (2 * mabwiser),
            target=">= 30x",
            met=two.decisions_per_second / (2 * mabwiser) >= 30,
            note="peers credited with perfect 2-core scaling",
        ),
        row(
            SECTION,
            "speechbandit factory path (one at a time)",
            factory,
            dps,
            ratio=one.decisions_per_second / factory,
            note="ratio = vectorized / factory",
        ),
    ]
