"""Simulation throughput on the field-study workload, one core and two.

The workload: the paper's R_u rates (uniform table), 5 cold-start pulls per arm
and 450 rounds per replication, 2000 replications (two chunks of 1000).

The reference is the floor of a vectorized Thompson decision: a plain loop of
``Generator.beta(alpha_t, beta_t).argmax(axis=1)`` over exactly the (R, 6)
parameter arrays the runner drew from in each of the 450 bandit rounds (rebuilt
from its history), chunk by chunk. The runner also draws the rewards, learns and
keeps the record; the ratio says what that costs. Runner, reference and the
two-worker run are interleaved, and each keeps its best of the repeats (the one
least disturbed by other processes on the machine).

One core is timed in CPU seconds of this process (``time.process_time``), the whole
``simulate()`` call against the whole reference loop: on a shared machine wall time
mostly measures the other processes. Two workers are timed in wall seconds of the
busiest worker's simulation (``SimulationResult.seconds``), against the same for
one worker: a speedup is a wall-time figure.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

from _common import ARM_NAMES, ENVIRONMENT, RATES, row
from speechbandit import ThompsonSampling
from speechbandit.sim import SimulationResult, simulate

SECTION = "simulation (field-study workload: R_u, 5 x 6 cold start + 450 rounds)"
REPLICATIONS = 2000
CHUNK = 1000
ROUNDS = 450
PULLS = 5
REPEATS = 7

FloatArray = npt.NDArray[np.float64]


def _posterior_path(result: SimulationResult) -> tuple[FloatArray, FloatArray]:
    """The Beta parameters of every bandit round, round-major: shape (rounds, R, K)."""
    k = len(result.arms)
    one_hot = result.chosen[:, :, None] == np.arange(k)
    wins = np.cumsum(one_hot * result.rewards[:, :, None], axis=1)
    pulls = np.cumsum(one_hot, axis=1)
    cold = result.pulls_per_arm * k
    # Round t draws from the posterior after rounds 0 .. t - 1 (the prior is (1, 1)).
    alpha = 1.0 + wins[:, cold - 1 : -1, :]
    beta = 1.0 + (pulls - wins)[:, cold - 1 : -1, :]
    return (
        np.ascontiguousarray(alpha.transpose(1, 0, 2)),
        np.ascontiguousarray(beta.transpose(1, 0, 2)),
    )


def _reference_seconds(alpha: FloatArray, beta: FloatArray) -> float:
    """The plain loop: per round and chunk one Generator.beta on (CHUNK, 6) and an argmax."""
    rng = np.random.default_rng(5)
    chunks = [
        (alpha[:, i : i + CHUNK], beta[:, i : i + CHUNK]) for i in range(0, alpha.shape[1], CHUNK)
    ]
    chunks = [(np.ascontiguousarray(a), np.ascontiguousarray(b)) for a, b in chunks]
    seconds = 0.0
    for a, b in chunks:
        start = time.process_time()
        for t in range(a.shape[0]):
            rng.beta(a[t], b[t]).argmax(axis=1)
        seconds += time.process_time() - start
    return seconds


def _run(workers: int) -> tuple[SimulationResult, float]:
    """A run and the CPU seconds this process spent in it."""
    start = time.process_time()
    result = simulate(
        "thompson",
        ENVIRONMENT,
        rounds=ROUNDS,
        pulls_per_arm=PULLS,
        replications=REPLICATIONS,
        chunk_size=CHUNK,
        seed=1,
        workers=workers,
    )
    return result, time.process_time() - start


def river_loop_dps(replications: int) -> float:
    from river import bandit, proba

    rng = np.random.default_rng(3)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    decisions = 0
    start = time.process_time()
    for r in range(replications):
        policy = bandit.ThompsonSampling(reward_obj=proba.Beta(), seed=r)
        order = rng.permutation(np.repeat(np.arange(6), PULLS)).tolist()
        u = rng.random(len(order) + ROUNDS).tolist()
        for t, i in enumerate(order):
            policy.update(ARM_NAMES[i], u[t] < RATES[i])
        for t in range(len(order), len(u)):
            arm = policy.pull(ARM_NAMES)
            policy.update(arm, u[t] < rates[arm])
        decisions += len(u)
    return decisions / (time.process_time() - start)


def mabwiser_loop_dps(replications: int) -> float:
    from mabwiser.mab import MAB, LearningPolicy

    rng = np.random.default_rng(3)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    decisions = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = time.process_time()
        for r in range(replications):
            mab = MAB(ARM_NAMES, LearningPolicy.ThompsonSampling(), seed=r)
            order = rng.permutation(np.repeat(np.arange(6), PULLS)).tolist()
            u = rng.random(len(order) + ROUNDS).tolist()
            mab.fit(
                [ARM_NAMES[i] for i in order], [int(u[t] < RATES[i]) for t, i in enumerate(order)]
            )
            for t in range(len(order), len(u)):
                arm = mab.predict()
                mab.partial_fit([arm], [int(u[t] < rates[arm])])
            decisions += len(u)
        return decisions / (time.process_time() - start)


def thompson_factory(arms: Any, seed: int) -> ThompsonSampling:
    return ThompsonSampling(arms, seed=seed)


def run() -> list[dict[str, Any]]:
    one: SimulationResult | None = None
    two: SimulationResult | None = None
    reference = cpu = np.inf
    path: tuple[FloatArray, FloatArray] | None = None
    for _ in range(REPEATS):
        result, seconds = _run(1)
        cpu = min(cpu, seconds)
        if one is None or result.seconds < one.seconds:
            one = result
        if path is None:
            path = _posterior_path(result)
        reference = min(reference, _reference_seconds(*path))
        pooled, _ = _run(2)
        if two is None or pooled.seconds < two.seconds:
            two = pooled
    assert one is not None and two is not None
    same = all(
        np.array_equal(a, b)
        for a, b in (
            (one.chosen, two.chosen),
            (one.rewards, two.rewards),
            (one.regret, two.regret),
            (one.alpha, two.alpha),
        )
    )
    decisions = one.decisions
    river = max(river_loop_dps(20) for _ in range(2))
    mabwiser = mabwiser_loop_dps(2)
    start = time.process_time()
    factory_run = simulate(thompson_factory, ENVIRONMENT, rounds=ROUNDS, replications=40, seed=1)
    factory = factory_run.decisions / (time.process_time() - start)
    dps = "decisions/s"
    ratio = reference / cpu
    speedup = one.seconds / two.seconds
    return [
        row(
            SECTION,
            "vectorized runner, 1 core (CPU time of the whole simulate call)",
            decisions / cpu,
            dps,
            ratio=ratio,
            target=">= 0.97",
            met=ratio >= 0.97,
            note="ratio = reference loop CPU time / runner CPU time, same replications",
        ),
        row(
            SECTION,
            "reference: Generator.beta + argmax loop over the same (1000, 6) arrays",
            decisions / reference,
            dps,
            note=f"{REPLICATIONS} x {ROUNDS} bandit rounds; credited with all {decisions:,} "
            "decisions",
        ),
        row(
            SECTION,
            "vectorized runner, workers=2 (wall time of the busiest worker)",
            two.decisions_per_second,
            dps,
            ratio=speedup,
            target=">= 1.8",
            met=speedup >= 1.8,
            note="ratio = 1-worker wall time / 2-worker wall time "
            f"({one.decisions_per_second:,.0f} decisions/s on 1 worker)",
        ),
        row(
            SECTION,
            "workers=1 and workers=2 give the same arrays",
            float(same),
            "bool",
            target="1",
            met=same,
        ),
        row(
            SECTION,
            "river loop, 1 core (CPU time)",
            river,
            dps,
            ratio=decisions / cpu / river,
            note="ratio = runner 1 core / river",
        ),
        row(
            SECTION,
            "MABWiser loop, 1 core (CPU time)",
            mabwiser,
            dps,
            ratio=decisions / cpu / mabwiser,
            note="ratio = runner 1 core / MABWiser",
        ),
        row(
            SECTION,
            "speechbandit factory path, one decision at a time (CPU time)",
            factory,
            dps,
            ratio=decisions / cpu / factory,
            note="ratio = vectorized / factory",
        ),
    ]


if __name__ == "__main__":
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from run import print_table

    print_table([{"section": SECTION, **item} for item in run()])
