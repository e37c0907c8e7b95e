"""Descriptive tables: the paper's Table 2 and Appendix Table A1.

Table 2 gives, per reward condition and arm, the cold-start trials and
successes, then over all of the condition's data (cold start included) the
trials ``n``, successes, success rate and *chosen rate*: the arm's share of
all interactions of the condition.  ``n`` counts interactions scored under the
condition's reward; the chosen rate counts every interaction, scored or not.
Percentages have one decimal, rounded half up from the exact fraction.

Table A1 sets each reward's Thompson-sampling data beside the uniform-sampling
data scored under the same reward.

Examples
--------
>>> from speechbandit.analysis.table import InteractionTable
>>> rows = [{"arm": "SC", "phase": "cold_start", "condition": "R_u", "R_u": 1},
...         {"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 0},
...         {"arm": "ND", "phase": "bandit", "condition": "R_u", "R_u": 1}]
>>> for row in descriptive_table(InteractionTable.from_rows(rows)):
...     print(row.arm, row.cold_n, row.cold_succ, row.n, row.succ,
...           row.succ_rate_pct, row.chosen_rate_pct)
SC 1 1 2 1 50.0 66.7
ND 0 0 1 1 100.0 33.3
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import attrs

from ..errors import InvalidArgumentError
from .table import REWARD_SIGNALS, InteractionTable

__all__ = [
    "ComparisonRow",
    "DescriptiveRow",
    "comparison_csv",
    "comparison_latex",
    "comparison_markdown",
    "descriptive_csv",
    "descriptive_latex",
    "descriptive_markdown",
    "descriptive_table",
    "percent",
    "uniform_comparison",
]

DESCRIPTIVE_COLUMNS = (
    "condition",
    "arm",
    "cold_n",
    "cold_succ",
    "n",
    "succ",
    "succ_rate_pct",
    "chosen_rate_pct",
)
COMPARISON_COLUMNS = (
    "reward",
    "arm",
    "ts_n",
    "ts_succ",
    "ts_succ_rate_pct",
    "uniform_n",
    "uniform_succ",
    "uniform_succ_rate_pct",
)
_LABELS = {"R_u": "user rating", "R_c": "conversation closure", "R_t": ">= 2 turns"}
_TEX_LABELS = {"R_u": "user rating", "R_c": "conversation closure", "R_t": r"$\geq$2 turns"}


def percent(part: int, whole: int) -> float | None:
    """``100 * part / whole`` to one decimal, rounded half up exactly (``None`` if ``whole == 0``).

    Examples
    --------
    >>> percent(114, 480), percent(1, 8), percent(0, 0)
    (23.8, 12.5, None)
    """
    if whole < 0 or part < 0 or part > whole:
        raise InvalidArgumentError(f"need 0 <= part <= whole, got {part} of {whole}")
    if whole == 0:
        return None
    tenths = (2000 * part + whole) // (2 * whole)
    return tenths / 10


def _fmt(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


@attrs.frozen
class DescriptiveRow:
    """One line of Table 2: a condition's arm, at cold start and over all data."""

    condition: str
    arm: str
    cold_n: int
    cold_succ: int
    n: int
    succ: int
    succ_rate_pct: float | None
    chosen_rate_pct: float | None


@attrs.frozen
class ComparisonRow:
    """One line of Table A1: an arm under one reward, Thompson sampling beside uniform."""

    reward: str
    arm: str
    ts_n: int
    ts_succ: int
    ts_succ_rate_pct: float | None
    uniform_n: int
    uniform_succ: int
    uniform_succ_rate_pct: float | None


def _counts(table: InteractionTable, signal: str, arm: str) -> tuple[int, int]:
    scores = [row.rewards[signal] for row in table if row.arm == arm]
    scored = [s for s in scores if s is not None]
    return len(scored), sum(scored)


def descriptive_table(table: InteractionTable) -> list[DescriptiveRow]:
    """Table 2: one row per reward condition present and per arm of the table."""
    rows: list[DescriptiveRow] = []
    for condition in REWARD_SIGNALS:
        data = table.select(condition=condition)
        if not len(data):
            continue
        cold = data.select(phase="cold_start")
        for arm in table.arm_names:
            cold_n, cold_succ = _counts(cold, condition, arm)
            n, succ = _counts(data, condition, arm)
            pulls = sum(1 for row in data if row.arm == arm)
            rows.append(
                DescriptiveRow(
                    condition=condition,
                    arm=arm,
                    cold_n=cold_n,
                    cold_succ=cold_succ,
                    n=n,
                    succ=succ,
                    succ_rate_pct=percent(succ, n),
                    chosen_rate_pct=percent(pulls, len(data)),
                )
            )
    return rows


def uniform_comparison(table: InteractionTable) -> list[ComparisonRow]:
    """Table A1: per reward with uniform data scored, Thompson sampling beside uniform."""
    uniform = table.select(condition="uniform")
    rows: list[ComparisonRow] = []
    for signal in REWARD_SIGNALS:
        if not any(row.rewards[signal] is not None for row in uniform):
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


def _cells(row: DescriptiveRow | ComparisonRow) -> list[str]:
    values = attrs.astuple(row)
    return [_fmt(v) if isinstance(v, float) or v is None else str(v) for v in values]


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[list[str]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(rows)


def descriptive_csv(rows: Sequence[DescriptiveRow], path: str | Path) -> None:
    """Write Table 2 as CSV with the columns ``condition, arm, cold_n, ..., chosen_rate_pct``."""
    _write_csv(Path(path), DESCRIPTIVE_COLUMNS, [_cells(r) for r in rows])


def comparison_csv(rows: Sequence[ComparisonRow], path: str | Path) -> None:
    """Write Table A1 as CSV (``reward, arm, ts_n, ..., uniform_succ_rate_pct``)."""
    _write_csv(Path(path), COMPARISON_COLUMNS, [_cells(r) for r in rows])


def _groups(rows: Sequence[DescriptiveRow | ComparisonRow]) -> dict[str, list[list[str]]]:
    groups: dict[str, list[list[str]]] = {}
    for row in rows:
        key = row.condition if isinstance(row, DescriptiveRow) else row.reward
        groups.setdefault(key, []).append(_cells(row)[1:])
    return groups


def _markdown(title: str, header: Sequence[str], body: list[list[str]]) -> str:
    lines = [f"**{title}**", "", "| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines) + "\n"


def descriptive_markdown(rows: Sequence[DescriptiveRow]) -> str:
    """Table 2 as Markdown, one table per condition.

    Examples
    --------
    >>> row = DescriptiveRow("R_u", "SC", 5, 3, 44, 18, 40.9, 9.2)
    >>> print(descriptive_markdown([row]))
    **R_u (user rating)**
    <BLANKLINE>
    | Arm | cold n | cold succ. | n | succ. | succ. rate % | chos. rate % |
    |---|---:|---:|---:|---:|---:|---:|
    | SC | 5 | 3 | 44 | 18 | 40.9 | 9.2 |
    <BLANKLINE>
    """
    header = ["Arm", "cold n", "cold succ.", "n", "succ.", "succ. rate %", "chos. rate %"]
    return "\n".join(
        _markdown(f"{c} ({_LABELS[c]})", header, body) for c, body in _groups(rows).items()
    )


def comparison_markdown(rows: Sequence[ComparisonRow]) -> str:
    """Table A1 as Markdown, one table per reward."""
    header = ["Arm", "TS n", "TS succ.", "TS succ. rate %", "U n", "U succ.", "U succ. rate %"]
    return "\n".join(
        _markdown(f"{c} ({_LABELS[c]})", header, body) for c, body in _groups(rows).items()
    )


def _tex(text: str) -> str:
    return text.replace("_", r"\_").replace("%", r"\%")


def _latex(groups: dict[str, list[list[str]]], head: list[str], caption: str) -> str:
    out = [r"% requires \usepackage{booktabs}", r"\begin{table}[t]", r"\centering"]
    out.append(r"\caption{" + caption + "}")
    for key, body in groups.items():
        label = _TEX_LABELS[key]
        out += [
            r"\begin{tabular}{l" + "c" * (len(body[0]) - 1) + "}",
            r"\toprule",
            rf"\multicolumn{{{len(body[0])}}}{{c}}{{${key}$ ({label})}} \\",
            *head,
            r"\midrule",
        ]
        out += [" & ".join(_tex(c) for c in cells) + r" \\" for cells in body]
        out += [r"\bottomrule", r"\end{tabular}", r"\medskip", ""]
    out.append(r"\end{table}")
    return "\n".join(out) + "\n"


def descriptive_latex(rows: Sequence[DescriptiveRow]) -> str:
    """Table 2 as LaTeX (booktabs), one tabular per condition, laid out as in the paper."""
    head = [
        r"& \multicolumn{2}{c}{Cold start} & \multicolumn{4}{c}{All data} \\",
        r"\cmidrule(lr){2-3} \cmidrule(lr){4-7}",
        r"Arm & $n$ & succ. & $n$ & succ. & succ. rate \% & chos. rate \% \\",
    ]
    return _latex(_groups(rows), head, "Descriptive statistics by reward condition and arm.")


def comparison_latex(rows: Sequence[ComparisonRow]) -> str:
    """Table A1 as LaTeX (booktabs): Thompson sampling beside uniform sampling, per reward."""
    head = [
        r"& \multicolumn{3}{c}{Thompson Sampling} & \multicolumn{3}{c}{Uniform Sampling} \\",
        r"\cmidrule(lr){2-4} \cmidrule(lr){5-7}",
        r"Arm & $n$ & succ. & succ. rate \% & $n$ & succ. & succ. rate \% \\",
    ]
    return _latex(_groups(rows), head, "Thompson sampling and uniform sampling, by reward.")
