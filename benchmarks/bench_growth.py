"""How the vectorized runner's cost grows with replications, rounds and arms.

Times are CPU seconds of the whole ``simulate()`` call (``time.process_time``), the best of
a few: on a shared machine wall time mostly measures the other processes.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from _common import ENVIRONMENT, row
from speechbandit import NamedArm
from speechbandit.sim import BernoulliEnvironment, simulate

SECTION = "growth (vectorized Thompson sampling, 1 core)"


def _cpu(environment: Any, replications: int, rounds: int, pulls: int) -> float:
    start = time.process_time()
    simulate(
        "thompson",
        environment,
        rounds=rounds,
        pulls_per_arm=pulls,
        replications=replications,
        seed=2,
    )
    return time.process_time() - start


def _seconds(environment: Any, replications: int, rounds: int, pulls: int = 5) -> float:
    """Best of three CPU times."""
    return min(_cpu(environment, replications, rounds, pulls) for _ in range(3))


def _arms(k: int) -> BernoulliEnvironment:
    rates = np.linspace(0.3, 0.7, k)
    return BernoulliEnvironment({NamedArm(f"arm{i}"): float(p) for i, p in enumerate(rates)})


def run() -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    note = "ratio = (time / base time) / (size / base size); 1.0 is linear"
    base = None
    for replications in (250, 500, 1000, 2000, 4000):
        seconds = _seconds(ENVIRONMENT, replications, 450)  # 480 decisions each
        base = base or (seconds, replications)
        rows.append(
            row(
                SECTION,
                f"replications {replications} x 480 rounds",
                seconds,
                "s",
                ratio=(seconds / base[0]) / (replications / base[1]),
                note=note,
            )
        )
    base = None
    for rounds in (120, 240, 480, 960):
        seconds = _seconds(ENVIRONMENT, 1000, rounds, pulls=0)
        base = base or (seconds, rounds)
        rows.append(
            row(
                SECTION,
                f"rounds {rounds} x 1000 replications (no cold start)",
                seconds,
                "s",
                ratio=(seconds / base[0]) / (rounds / base[1]),
                note=note,
            )
        )
    base = None
    for k in (6, 12, 48):
        # The same 480 decisions per replication whatever K: the cold start shrinks.
        pulls = 30 // k if k <= 30 else 0
        environment = _arms(k)
        seconds = min(_cpu(environment, 1000, 480 - pulls * k, pulls) for _ in range(2))
        base = base or (seconds, k)
        rows.append(
            row(
                SECTION,
                f"arms {k} (1000 x 480)",
                seconds,
                "s",
                ratio=(seconds / base[0]) / (k / base[1]),
                note="ratio = (time / 6-arm time) / (K / 6): one Beta draw per arm per decision",
            )
        )
    return rows
