"""Interaction tables for the analysis tests: the paper's counts and simulated deployments."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from speechbandit import SPEECH_ARMS, ThompsonSampling

DATA = Path(__file__).parent / "data"
ARMS = [arm.name for arm in SPEECH_ARMS]
COLUMNS = [
    "arm", "phase", "condition", "R_u", "R_c", "R_t", "rating", "timestamp", "propensity",
    "decision_id", "crowd", "group", "ask_direction", "motivation",
]  # fmt: skip


def paper_counts() -> dict[str, Any]:
    """The paper's Table 2 and Table A1 counts and printed percentages (tests/data)."""
    with open(DATA / "paper_table2.json", encoding="utf-8") as handle:
        data: dict[str, Any] = json.load(handle)
    return data


def paper_rows() -> list[dict[str, Any]]:
    """One row per interaction whose counts are exactly the paper's Table 2 and Table A1."""
    counts = paper_counts()
    rows: list[dict[str, Any]] = []
    for condition, tables in counts["thompson"].items():
        for phase, key in (("cold_start", "cold_start"), ("bandit", "all")):
            for arm in ARMS:
                n, succ = tables[key][arm]
                if phase == "bandit":
                    cold_n, cold_succ = tables["cold_start"][arm]
                    n, succ = n - cold_n, succ - cold_succ
                for i in range(n):
                    rows.append(
                        {"arm": arm, "phase": phase, "condition": condition,
                         condition: int(i < succ)}
                    )  # fmt: skip
    uniform = counts["uniform"]
    for arm in ARMS:
        n = uniform["R_u"]["counts"][arm][0]
        for i in range(n):
            row: dict[str, Any] = {"arm": arm, "phase": "uniform", "condition": "uniform"}
            for signal in ("R_u", "R_c", "R_t"):
                row[signal] = int(i < uniform[signal]["counts"][arm][1])
            rows.append(row)
    return rows


def write_csv(rows: list[dict[str, Any]], path: Path) -> Path:
    """Write rows with the interaction table's columns (missing values empty)."""
    import csv

    columns = [c for c in COLUMNS if any(c in row for row in rows)]
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            writer.writerow({c: "" if row.get(c) is None else row[c] for c in columns})
    return path


def success_probability(arm: str, crowd: str, motivation: str) -> float:
    """The simulated world: SC baseline 0.4, crowds hurt ND, education helps FD."""
    eta = -0.4 + {"SC": 0.0, "SD": 0.2, "NC": 0.6, "ND": 0.5, "FC": -0.2, "FD": 0.1}[arm]
    eta += 0.3 * (crowd == "yes") - 0.2 * (motivation == "education")
    eta += -1.2 * (arm == "ND" and crowd == "yes") + 1.4 * (
        arm == "FD" and motivation == "education"
    )
    return float(1 / (1 + np.exp(-eta)))


def simulated_rows(seed: int, *, n_bandit: int = 200, n_uniform: int = 180) -> list[dict[str, Any]]:
    """A deployment: per condition 5 cold-start pulls per arm then Thompson sampling, plus a
    uniform log scored under all three rewards; contexts drawn at random, propensities logged."""
    rng = np.random.default_rng(seed)
    rows: list[dict[str, Any]] = []
    clock = 1_700_000_000.0

    def context() -> dict[str, str]:
        return {
            "crowd": str(rng.choice(["no", "yes"])),
            "group": str(rng.choice(["group", "single"])),
            "ask_direction": str(rng.choice(["no", "yes"], p=[0.8, 0.2])),
            "motivation": str(rng.choice(["function", "curiosity", "education"])),
        }

    def outcome(arm: str, ctx: dict[str, str], shift: float) -> int:
        p = success_probability(arm, ctx["crowd"], ctx["motivation"])
        return int(rng.random() < min(max(p + shift, 0.01), 0.99))

    shifts = {"R_u": 0.0, "R_c": -0.1, "R_t": 0.05}
    for condition in ("R_u", "R_c", "R_t"):
        policy = ThompsonSampling(SPEECH_ARMS, seed=int(rng.integers(2**31)))
        cold = [a for a in ARMS for _ in range(5)]
        rng.shuffle(cold)
        for t in range(len(cold) + n_bandit):
            ctx = context()
            if t < len(cold):
                arm, phase, mu = cold[t], "cold_start", 1 / 6
            else:
                shares = policy.propensities()
                choice = policy.select()
                arm, phase, mu = choice.name, "bandit", shares[choice.name]
            reward = outcome(arm, ctx, shifts[condition])
            policy.update(arm, reward)
            clock += 60.0
            rows.append(
                {"arm": arm, "phase": phase, "condition": condition, condition: reward,
                 "timestamp": clock, "propensity": mu,
                 "decision_id": f"{condition}-{t}", **ctx}
            )  # fmt: skip
    for t in range(n_uniform):
        ctx = context()
        arm = str(rng.choice(ARMS))
        row: dict[str, Any] = {"arm": arm, "phase": "uniform", "condition": "uniform",
                               "timestamp": clock + 60.0 * t, "propensity": 1 / 6,
                               "decision_id": f"uniform-{t}", **ctx}  # fmt: skip
        for signal, shift in shifts.items():
            row[signal] = outcome(arm, ctx, shift)
        row["rating"] = int(rng.integers(1, 8))
        rows.append(row)
    return rows
