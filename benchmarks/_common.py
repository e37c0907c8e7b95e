"""What the benchmark modules share: rows, timing, the peers and the environment."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from speechbandit.sim import paper_environment

#: The field study's R_u rates under uniform sampling: the benchmark's world.
ENVIRONMENT = paper_environment("R_u", "uniform")
ARM_NAMES = [arm.name for arm in ENVIRONMENT.arms]
RATES = ENVIRONMENT.probabilities(0, {})


def row(
    section: str,
    name: str,
    value: float,
    unit: str,
    *,
    ratio: float | None = None,
    target: str | None = None,
    met: bool | None = None,
    note: str = "",
) -> dict[str, Any]:
    """One line of the benchmark table (and of results.json)."""
    return {
        "section": section,
        "name": name,
        "value": value,
        "unit": unit,
        "ratio": ratio,
        "target": target,
        "met": met,
        "note": note,
    }


def best_of(repeats: int, measure: Callable[[], float]) -> float:
    """The smallest of ``repeats`` timings (the least disturbed by other processes)."""
    return min(measure() for _ in range(repeats))


def per_decision_median(
    decide: Callable[[int], None], decisions: int, batch: int = 50
) -> tuple[float, float]:
    """Median and mean seconds per call of ``decide(i)``, timed in batches of ``batch``."""
    times = []
    clock = time.perf_counter
    i = 0
    while i < decisions:
        start = clock()
        for j in range(i, i + batch):
            decide(j)
        times.append((clock() - start) / batch)
        i += batch
    return float(np.median(times)), float(np.mean(times))
