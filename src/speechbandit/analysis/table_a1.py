"""The paper's Appendix Table A1: each reward's Thompson-sampling data beside uniform sampling.

For every reward signal scored on the uniform-sampling rows, and per arm, the
Thompson-sampling condition that learnt from that signal (all its rows) beside
the uniform rows scored under the same signal.  Units as in :mod:`.table2`:
counts are whole numbers of interactions, the rates are percentages with one
decimal rounded half up (:func:`~speechbandit.analysis.table2.percent`).

Examples
--------
>>> from speechbandit.analysis.interaction_table import InteractionTable
>>> log = [{"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 1},
...        {"arm": "SC", "phase": "uniform", "condition": "uniform", "R_u": 0},
...        {"arm": "ND", "phase": "uniform", "condition": "uniform", "R_u": 1}]
>>> [(r.arm, r.ts_n, r.ts_succ_rate_pct, r.uniform_n, r.uniform_succ_rate_pct)
...  for r in uniform_comparison(InteractionTable.from_rows(log))]
[('SC', 1, 100.0, 1, 0.0), ('ND', 0, None, 1, 100.0)]
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final

import attrs

from .table2 import latex_tables, markdown_table, percent, signal_title

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .interaction_table import InteractionTable

__all__ = [
    "ComparisonRow",
    "comparison_csv",
    "comparison_latex",
    "comparison_markdown",
    "uniform_comparison",
]

COMPARISON_COLUMNS: Final = (
    "reward",
    "arm",
    "ts_n",
    "ts_succ",
    "ts_succ_rate_pct",
    "uniform_n",
    "uniform_succ",
    "uniform_succ_rate_pct",
)


@attrs.frozen
class ComparisonRow:
    """One line of Table A1: an arm under one reward, Thompson sampling beside uniform."""

    reward: str
    arm: str
    ts_n: int
    ts_succ: float
    ts_succ_rate_pct: float | None
    uniform_n: int
    uniform_succ: float
    uniform_succ_rate_pct: float | None


def _counts(table: InteractionTable, signal: str, arm: str) -> tuple[int, float]:
    scored = [s for row in table if row.arm == arm and (s := row.outcome(signal)) is not None]
    total = sum(scored)
    return len(scored), int(total) if float(total).is_integer() else float(total)


def uniform_comparison(table: InteractionTable) -> list[ComparisonRow]:
    """Table A1: per reward with uniform data scored, Thompson sampling beside uniform."""
    uniform = table.select(condition="uniform")
    rows: list[ComparisonRow] = []
    for signal in uniform.scored_signals():
        if signal.endswith("_transcript"):  # a value recorded beside another signal's
            continue
        thompson = table.select(condition=signal)
        for arm in table.arm_names:
            ts_n, ts_succ = _counts(thompson, signal, arm)
            u_n, u_succ = _counts(uniform, signal, arm)
            rows.append(
                ComparisonRow(
                    reward=signal,
                    arm=arm,
                    ts_n=ts_n,
                    ts_succ=ts_succ,
                    ts_succ_rate_pct=percent(ts_succ, ts_n),
                    uniform_n=u_n,
                    uniform_succ=u_succ,
                    uniform_succ_rate_pct=percent(u_succ, u_n),
                )
            )
    return rows


def _cells(row: ComparisonRow) -> list[str]:
    return [
        "" if v is None else f"{v:.1f}" if isinstance(v, float) else str(v)
        for v in attrs.astuple(row)
    ]


def comparison_csv(rows: Sequence[ComparisonRow], path: str | Path) -> None:
    """Write Table A1 as CSV (``reward, arm, ts_n, ..., uniform_succ_rate_pct``)."""
    with open(Path(path), "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COMPARISON_COLUMNS)
        writer.writerows(_cells(r) for r in rows)


def _groups(rows: Sequence[ComparisonRow]) -> dict[str, list[list[str]]]:
    groups: dict[str, list[list[str]]] = {}
    for row in rows:
        groups.setdefault(row.reward, []).append(_cells(row)[1:])
    return groups


def comparison_markdown(rows: Sequence[ComparisonRow]) -> str:
    """Table A1 as Markdown, one table per reward."""
    header = ["Arm", "TS n", "TS succ.", "TS succ. rate %", "U n", "U succ.", "U succ. rate %"]
    return "\n".join(
        markdown_table(signal_title(c), header, body) for c, body in _groups(rows).items()
    )


def comparison_latex(rows: Sequence[ComparisonRow]) -> str:
    """Table A1 as LaTeX (booktabs): Thompson sampling beside uniform sampling, per reward."""
    head = [
        r"& \multicolumn{3}{c}{Thompson Sampling} & \multicolumn{3}{c}{Uniform Sampling} \\",
        r"\cmidrule(lr){2-4} \cmidrule(lr){5-7}",
        r"Arm & $n$ & succ. & succ. rate \% & $n$ & succ. & succ. rate \% \\",
    ]
    return latex_tables(_groups(rows), head, "Thompson sampling and uniform sampling, by reward.")
