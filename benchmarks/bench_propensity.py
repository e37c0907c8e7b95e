"""Exact Thompson-sampling propensities for six arms: time per call and accuracy.

``thompson_propensities`` (fast path with its fallback) against the careful path
alone, which is the previous implementation kept verbatim as the fallback, on
three typical states; then the largest difference between the two over a few
hundred seeded random states.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from _common import per_decision_median, row
from speechbandit import propensity
from speechbandit.propensity import thompson_propensities

SECTION = "exact propensities (6 arms)"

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


def old_implementation(alpha: list[float], beta: list[float]) -> np.ndarray[Any, Any]:
    """The previous algorithm (now the careful fallback), with the same validation."""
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


def run(calls: int = 5000, cases: int = 300) -> list[dict[str, Any]]:
    """Median microseconds per call for the three states, and the worst error."""
    rows = []
    us = 1e6
    for name, (alpha, beta) in STATES.items():

        def new_call(_: int, alpha: list[float] = alpha, beta: list[float] = beta) -> None:
            thompson_propensities(alpha, beta)

        def old_call(_: int, alpha: list[float] = alpha, beta: list[float] = beta) -> None:
            old_implementation(alpha, beta)

        new, new_mean = per_decision_median(new_call, calls)
        old, _ = per_decision_median(old_call, calls // 5)
        rows.append(
            row(
                SECTION,
                f"thompson_propensities, {name}",
                new * us,
                "us",
                ratio=old / new,
                target="<= 50",
                met=new * us <= 50.0,
                note=f"mean {new_mean * us:.1f} us; previous {old * us:.1f} us; ratio = old / new",
            )
        )
    worst = 0.0
    fast = 0
    for alpha, beta in random_states(cases):
        got = thompson_propensities(alpha, beta)
        worst = max(worst, float(np.abs(got - old_implementation(alpha, beta)).max()))
        fast += propensity._fast(propensity._validate(alpha, beta), 6) is not None
    rows.append(
        row(
            SECTION,
            f"max |new - previous| over {cases} random states",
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
