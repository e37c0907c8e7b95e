"""Exact Thompson-sampling propensities: time per call, accuracy, and growth in arms.

Scenarios: six arms in three typical states (the fast path); six-arm skewed
states that fall back to the careful path; 1,000 arms (bandit posteriors,
identical arms, log-uniform parameters) with pruning, timed and with their
peak memory; and the largest difference between the fast and the careful
paths over a few hundred seeded random states. Per-call figures are the
median, the mean and the p99 of single calls.
"""

from __future__ import annotations

import math
import time
import tracemalloc
from typing import Any

import numpy as np

from _common import row
from speechbandit import propensity
from speechbandit.propensity import thompson_propensities

SECTION = "exact propensities"

STATES: dict[str, tuple[list[float], list[float]]] = {
    "(1,1) x 6": ([1.0] * 6, [1.0] * 6),
    "field-study end state": (
        [19.0, 20.0, 63.0, 147.0, 7.0, 25.0],
        [27.0, 21.0, 37.0, 95.0, 11.0, 20.0],
    ),
    "mixed state": (
        [1.0, 0.5, 2000.0, 300.0, 3.0, 1.0],
        [1.0, 0.5, 2100.0, 280.0, 2.0, 1.0],
    ),
}

#: Very skewed arms: too many panels for the fast grid; they used to take the careful
#: path and now take the piecewise grid.
SKEWED: dict[str, tuple[list[float], list[float]]] = {
    "skewed, 6 arms": (
        [27.37, 4.07, 0.32, 0.07, 13.77, 0.06],
        [0.05, 3.3, 7.72, 2.14, 14.01, 31.93],
    ),
    "skewed, 3 arms": ([5000.0, 0.05, 1.0], [0.05, 5000.0, 1.0]),
}


def many_arms(k: int = 1000, seed: int = 1) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    pulls = rng.integers(0, 500, k)
    wins = rng.binomial(pulls, rng.uniform(0.2, 0.8, k))
    log = (math.log(0.05), math.log(5000.0))
    return {
        f"{k} bandit posteriors": (1.0 + wins, 1.0 + pulls - wins),
        f"{k} identical arms": (np.ones(k), np.ones(k)),
        f"{k} log-uniform in [0.05, 5000]": (
            np.exp(rng.uniform(*log, k)),
            np.exp(rng.uniform(*log, k)),
        ),
    }


def per_call(alpha: Any, beta: Any, calls: int) -> tuple[float, float, float]:
    """Median, mean and p99 seconds of single calls."""
    thompson_propensities(alpha, beta)
    clock = time.perf_counter
    times = []
    for _ in range(calls):
        start = clock()
        thompson_propensities(alpha, beta)
        times.append(clock() - start)
    return float(np.median(times)), float(np.mean(times)), float(np.percentile(times, 99))


def careful_only(alpha: list[float], beta: list[float]) -> np.ndarray[Any, Any]:
    """The careful path alone (the previous implementation, kept as the fallback)."""
    both = propensity._validate(alpha, beta)
    return propensity._careful(both, len(alpha))


def random_states(count: int, seed: int = 2024) -> list[tuple[list[float], list[float]]]:
    """Six-arm states: half bandit posteriors (1 + successes, 1 + failures), half
    log-uniform parameters in [0.05, 5000]."""
    rng = np.random.default_rng(seed)
    states = []
    for i in range(count):
        if i % 2:
            pulls = rng.integers(0, 3000, 6)
            wins = rng.binomial(pulls, rng.uniform(0.05, 0.95, 6))
            alpha, beta = 1.0 + wins, 1.0 + pulls - wins
        else:
            alpha = np.exp(rng.uniform(math.log(0.05), math.log(5000.0), 6))
            beta = np.exp(rng.uniform(math.log(0.05), math.log(5000.0), 6))
        states.append((alpha.tolist(), beta.tolist()))
    return states


def run(calls: int = 3000, cases: int = 300) -> list[dict[str, Any]]:
    rows = []
    us = 1e6
    for group, states, target in (("six arms", STATES, 40.0), ("skewed", SKEWED, 60.0)):
        for name, (alpha, beta) in states.items():
            median, mean, p99 = per_call(alpha, beta, calls)
            rows.append(
                row(
                    SECTION,
                    f"{group}: {name}, mean",
                    mean * us,
                    "us",
                    target=f"<= {target:g}",
                    note=f"median {median * us:.1f} us, p99 {p99 * us:.1f} us",
                )
            )
    for name, (alpha, beta) in many_arms().items():
        tracemalloc.start()
        thompson_propensities(alpha, beta)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        median, mean, p99 = per_call(alpha, beta, 15)
        kept = int(np.count_nonzero(thompson_propensities(alpha, beta)))
        rows.append(
            row(
                SECTION,
                f"1,000 arms: {name}, mean",
                mean * 1e3,
                "ms",
                target="<= 50",
                note=f"median {median * 1e3:.1f} ms; peak memory {peak / 1e6:.1f} MB; "
                f"{kept} arms kept by pruning",
            )
        )
    worst = 0.0
    fast = 0
    for alpha, beta in random_states(cases):
        got = thompson_propensities(alpha, beta)
        worst = max(worst, float(np.abs(got - careful_only(alpha, beta)).max()))
        fast += propensity._fast(propensity._validate(alpha, beta), 6) is not None
    rows.append(
        row(
            SECTION,
            f"max |fast - careful| over {cases} random six-arm states",
            worst,
            "abs",
            target="<= 1e-6",
            met=worst <= 1e-6,
            note=f"{fast} of {cases} took the fast path",
        )
    )
    return rows


if __name__ == "__main__":
    for item in run():
        print(f"{item['name']:<60} {item['value']:10.3g} {item['unit']:<4} {item['note']}")
