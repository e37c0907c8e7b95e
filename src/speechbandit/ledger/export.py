"""The interaction table: one row per decision, every reward signal a column.

Columns, in order (docs/interaction-table.md describes each): ``timestamp``,
``decision_id``, ``robot_id``, ``arm``, ``phase``, ``condition``, one column
per reward signal (sorted by name), ``expired``, ``propensity``, then one per
context key (sorted; a key that equals another column's name is written
``context.<key>``).
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .errors import CorruptStoreError
from .store import EventStore, open_store

__all__ = ["export_csv", "interaction_rows", "interactions", "write_csv"]

_LEADING = ("timestamp", "decision_id", "robot_id", "arm", "phase", "condition")


def interaction_rows(store: EventStore) -> list[dict[str, Any]]:
    """The interaction table of an open store, as dicts in column order."""
    decisions: dict[str, dict[str, Any]] = {}
    signals: set[str] = set()
    for seq, event in store.events():
        kind = event["type"]
        if kind == "decision":
            # A uniform policy's log is the analysis' unbiased baseline (Table A1, replay).
            uniform = event["policy"] in ("uniform", "Uniform")  # the kind; old logs: the class
            decisions[event["id"]] = {
                "time": event["time"],
                "decision_id": event["id"],
                "robot_id": event["robot"],
                "arm": event["arm"],
                "phase": "uniform"
                if uniform
                else "cold_start"
                if event["cold_start"]
                else "bandit",
                "condition": "uniform" if uniform else event["learn_from"],
                "learn_from": event["learn_from"],
                "propensity": float(event["propensity"]),
                "context": event["context"],
                "rewards": {},
                "expired": None,
            }
        elif kind in ("reward", "expiry"):
            row = decisions.get(event["id"])
            if row is None:
                raise CorruptStoreError(
                    f"{store.where(seq)}: {kind} for unknown decision {event['id']!r}"
                )
            if kind == "reward":
                row["rewards"][event["signal"]] = float(event["value"])
                signals.add(event["signal"])
            else:
                row["expired"] = event["outcome"]
                if event["outcome"] == "failure":  # the policy learnt a 0: so does the table
                    row["rewards"][row["learn_from"]] = 0.0
                    signals.add(row["learn_from"])
    signal_columns = sorted(signals)
    fixed = set(_LEADING) | set(signal_columns) | {"expired", "propensity"}
    context_keys = sorted({key for row in decisions.values() for key in row["context"]})
    context_columns = {key: (f"context.{key}" if key in fixed else key) for key in context_keys}
    table = []
    for row in decisions.values():
        record: dict[str, Any] = {
            "timestamp": datetime.fromtimestamp(row["time"], UTC).isoformat(),
            "decision_id": row["decision_id"],
            "robot_id": row["robot_id"],
            "arm": row["arm"],
            "phase": row["phase"],
            "condition": row["condition"],
        }
        for signal in signal_columns:
            record[signal] = row["rewards"].get(signal)
        record["expired"] = row["expired"]
        record["propensity"] = row["propensity"]
        for key, column in context_columns.items():
            record[column] = row["context"].get(key)
        table.append(record)
    return table


def interactions(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The interaction table of the store at ``path`` (opened read-only), one dict per decision.

    Missing values (no reward of that signal, no such context key) are None;
    ``timestamp`` is an ISO 8601 UTC string. The analysis reads stores
    through this function.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "mall.jsonl"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=2)) as learner:
    ...     first = learner.decide({"noise_db": 62})
    ...     _ = learner.reward(first.id, 1.0)
    ...     _ = learner.reward(first.id, 7, signal="rating")
    >>> row = interactions(path)[0]
    >>> row["R_u"], row["rating"], row["noise_db"], row["phase"], row["condition"]
    (1.0, 7.0, 62, 'bandit', 'R_u')
    """
    store = open_store(path, readonly=True)
    try:
        return interaction_rows(store)
    finally:
        store.close()


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, (dict, list)):
        return json.dumps(value, separators=(",", ":"))
    return value


def write_csv(rows: Iterable[dict[str, Any]], path: str | os.PathLike[str]) -> int:
    """Write interaction rows as CSV (a header, then one line per row); the row count."""
    table = list(rows)
    columns = list(table[0]) if table else [*_LEADING, "expired", "propensity"]
    target = Path(path)
    with target.open("w", newline="", encoding="utf-8") as file:
        writer = csv.writer(file)
        writer.writerow(columns)
        writer.writerows([_cell(row.get(column)) for column in columns] for row in table)
    return len(table)


def export_csv(store_path: str | os.PathLike[str], csv_path: str | os.PathLike[str]) -> int:
    """Write the interaction table of the store at ``store_path`` to ``csv_path``."""
    return write_csv(interactions(store_path), csv_path)
