"""Ledger speed: durable decide + reward, replay of 10^6 events, exact propensities.

Run ``python benchmarks/ledger.py``; :func:`run` returns the rows printed.
Targets (from the ledger issue): decide + reward p99 <= 2 ms on SQLite,
replaying 10^6 events <= 3 s, exact propensities for six arms <= 50 us.
"""

from __future__ import annotations

import tempfile
import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling, thompson_propensities
from speechbandit.arms import arm_to_dict
from speechbandit.ledger import open_store, replay
from speechbandit.ledger.events import FORMAT, VERSION
from speechbandit.ledger.ids import DecisionIds

Row = dict[str, Any]


def durable_calls(folder: Path, suffix: str, rounds: int = 400) -> list[Row]:
    """p50/p99 of decide + reward (each fsynced) on a fresh store of the field study's policy."""
    rng = np.random.default_rng(1)
    both, decide, reward = [], [], []
    with Learner.open(folder / f"calls{suffix}", ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
        for _ in range(rounds):
            start = time.perf_counter()
            decision = learner.decide({"visitors": int(rng.integers(1, 5))})
            middle = time.perf_counter()
            learner.reward(decision.id, float(rng.random() < 0.5))
            end = time.perf_counter()
            both.append(end - start)
            decide.append(middle - start)
            reward.append(end - middle)
    name = "SQLite" if suffix == ".db" else "JSONL"
    rows = []
    for label, samples in (("decide+reward", both), ("decide", decide), ("reward", reward)):
        for q in (50, 99):
            rows.append(
                {
                    "name": f"{name} {label} p{q}",
                    "value": float(np.percentile(samples, q)) * 1e3,
                    "unit": "ms",
                    "target": "<= 2" if (suffix, label, q) == (".db", "decide+reward", 99) else "",
                }
            )
    return rows


def bulk_store(path: Path, events: int = 1_000_000, delay: int = 3) -> dict[str, Any]:
    """Write ``events`` events (decisions, each rewarded ``delay`` decisions later) in bulk.

    The bulk path skips the per-decision propensity quadrature and the
    per-call fsync, and writes a checkpoint with the last decision only (a
    live store has one with every decision; replay reads only the last).
    Returns the policy state a replay must rebuild.
    """
    policy = ThompsonSampling(SPEECH_ARMS, seed=3)
    rng = np.random.default_rng(3)
    ids = DecisionIds(node=1)
    robot = "bench"
    arms = {arm.name: arm_to_dict(arm) for arm in SPEECH_ARMS}
    config = policy.config()
    shares = {arm.name: 1 / 6 for arm in SPEECH_ARMS}
    store = open_store(path)
    batch: list[dict[str, Any]] = [
        {
            "v": VERSION,
            "type": "config",
            "time": 0.0,
            "robot": robot,
            "format": FORMAT,
            "reason": "created",
            "policy": policy.name,
            "policy_config": config,
            "learn_from": "R_u",
            "reward_timeout": None,
            "timeout_outcome": "no_reward",
            "checkpoint": policy.to_dict(),
        }
    ]
    waiting: list[tuple[str, str]] = []
    written = 1
    decisions = (events - 1 + delay) // 2
    clock = 1_700_000_000.0
    for number in range(decisions):
        clock += 1.0
        arm = policy.select()
        did = ids.next(clock)
        event = {
            "v": VERSION,
            "type": "decision",
            "time": clock,
            "robot": robot,
            "id": did,
            "arm": arm.name,
            "arm_spec": arms[arm.name],
            "context": {"visitors": 2},
            "propensity": 1 / 6,
            "propensities": shares,
            "policy": policy.name,
            "policy_config": config,
            "posteriors": {},
            "cold_start": False,
            "learn_from": "R_u",
        }
        if number == decisions - 1:
            event["checkpoint"] = policy.to_dict()
        batch.append(event)
        written += 1
        waiting.append((did, arm.name))
        if len(waiting) > delay and written < events:
            rewarded, name = waiting.pop(0)
            value = float(rng.random() < 0.5)
            policy.update(name, value, timestamp=clock)
            batch.append(
                {
                    "v": VERSION,
                    "type": "reward",
                    "time": clock,
                    "robot": robot,
                    "id": rewarded,
                    "arm": name,
                    "signal": "R_u",
                    "value": value,
                    "source": None,
                    "learn": True,
                }
            )
            written += 1
        if len(batch) >= 20_000:
            store.append(batch)
            batch = []
    while written < events and waiting:
        rewarded, name = waiting.pop(0)
        clock += 1.0
        policy.update(name, 1.0, timestamp=clock)
        batch.append(
            {
                "v": VERSION,
                "type": "reward",
                "time": clock,
                "robot": robot,
                "id": rewarded,
                "arm": name,
                "signal": "R_u",
                "value": 1.0,
                "source": None,
                "learn": True,
            }
        )
        written += 1
    store.append(batch)
    store.close()
    return {"state": policy.to_dict(), "events": written}


def replays(folder: Path, events: int) -> list[Row]:
    """Time Learner.open (checkpoint + tail) and a full replay on bulk stores of both kinds."""
    rows = []
    for suffix, name in ((".db", "SQLite"), (".jsonl", "JSONL")):
        path = folder / f"bulk{suffix}"
        built = bulk_store(path, events)
        start = time.perf_counter()
        with Learner.open(path, readonly=True) as learner:
            elapsed = time.perf_counter() - start
            if learner.policy.to_dict() != built["state"]:
                raise AssertionError(f"{name}: the rebuilt policy differs from the live one")
            count = len(learner)
        rows.append(
            {
                "name": f"{name} open: replay {built['events']:.0e} events ({count} decisions)",
                "value": elapsed,
                "unit": "s",
                "target": "<= 3",
            }
        )
        start = time.perf_counter()
        rebuilt = replay(path)
        elapsed = time.perf_counter() - start
        posteriors = {arm.name: rebuilt.posterior(arm) for arm in rebuilt.arms}  # type: ignore[attr-defined]
        expected = ThompsonSampling.from_dict(built["state"])
        if posteriors != {arm.name: expected.posterior(arm) for arm in expected.arms}:
            raise AssertionError(f"{name}: the replayed posteriors differ")
        rows.append(
            {
                "name": f"{name} replay(): every reward from the start, whole events parsed",
                "value": elapsed,
                "unit": "s",
                "target": "",
            }
        )
    return rows


def propensities(samples: int = 1_000_000) -> list[Row]:
    """Time thompson_propensities for six arms; its error against a Monte Carlo estimate."""
    alpha = np.array([3.0, 12.0, 7.5, 20.0, 1.0, 9.0])
    beta = np.array([5.0, 6.0, 7.5, 11.0, 1.0, 4.0])
    repeat = 2000
    timings = timeit.repeat(lambda: thompson_propensities(alpha, beta), number=repeat, repeat=5)
    seconds = min(timings)
    exact = thompson_propensities(alpha, beta)
    rng = np.random.default_rng(12345)
    draws = rng.beta(alpha, beta, size=(samples, alpha.size))
    estimate = np.bincount(draws.argmax(axis=1), minlength=alpha.size) / samples
    error = float(np.abs(exact - estimate).max())
    standard = float(np.sqrt(exact * (1 - exact) / samples).max())
    return [
        {
            "name": f"exact propensities, six arms (max |exact - MC| {error:.1e})",
            "value": seconds / repeat * 1e6,
            "unit": "us",
            "target": "<= 50",
        },
        {
            "name": f"  max |exact - Monte Carlo| ({samples:.0e} draws; MC s.e. {standard:.1e})",
            "value": error,
            "unit": "",
            "target": "",
        },
    ]


def run(events: int = 1_000_000) -> list[Row]:
    """Every measurement, as rows of name, value, unit and target."""
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        rows = durable_calls(folder, ".db") + durable_calls(folder, ".jsonl")
        rows += replays(folder, events)
    return rows + propensities()


def main() -> None:
    """Print the table."""
    rows = run()
    width = max(len(row["name"]) for row in rows)
    print(f"{'measurement':<{width}}  {'value':>10}  {'unit':<4}  target")
    for row in rows:
        print(f"{row['name']:<{width}}  {row['value']:>10.4g}  {row['unit']:<4}  {row['target']}")


if __name__ == "__main__":
    main()
