"""How the vectorized runner's cost grows with replications, rounds and arms."""

from __future__ import annotations

from typing import Any

import numpy as np

from _common import ENVIRONMENT, row
from speechbandit import NamedArm
from speechbandit.sim import BernoulliEnvironment, simulate

SECTION = "growth (vectorized Thompson sampling, 1 core)"


def _seconds(environment: Any, replications: int, rounds: int, cold_start: int = 5) -> float:
    """Best of three simulation times."""
    return min(
        simulate(
            "thompson",
            environment,
            rounds=rounds,
            pulls_per_arm=cold_start,
            replications=replications,
            seed=2,
        ).seconds
        for _ in range(3)
    )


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
        seconds = _seconds(ENVIRONMENT, 1000, rounds, cold_start=0)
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
        seconds = min(
            simulate(
                "thompson",
                environment,
                rounds=480 - pulls * k,
                pulls_per_arm=pulls,
                replications=1000,
                seed=2,
            ).seconds
            for _ in range(2)
        )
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
