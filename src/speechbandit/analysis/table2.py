"""The paper's Table 2: per condition and arm, trials, successes, success rate and chosen rate.

One row type, :class:`Table2Row`, and one implementation, shared by the
analysis of a deployment log (:func:`table2`) and by the simulator
(:func:`table2_rows`, called with plain per-arm counts).

Units, fixed once for every caller:

* every count (``n``, ``pulls``, ``total``, ``cold_n``) is a whole number of
  interactions; for a simulation, summed over its ``replications`` (divide by
  :attr:`Table2Row.replications` for the mean per replication);
* ``successes`` is the sum of the rewards (a whole number for 0/1 rewards);
* :attr:`~Table2Row.success_rate` and :attr:`~Table2Row.chosen_rate` are
  *fractions* in [0, 1], exact quotients of those counts;
* the paper's percentages with one decimal, rounded half up from the exact
  fraction (:func:`percent`), are :attr:`~Table2Row.success_rate_pct` and
  :attr:`~Table2Row.chosen_rate_pct`; the CSV, Markdown and LaTeX renderings
  print those, in columns whose names end in ``_pct``.

``n`` counts the interactions scored under the condition's reward; the chosen
rate counts every interaction of the arm (``pulls``), scored or not, out of all
the condition's interactions (``total``).  The cold-start columns count the
cold-start phase's scored trials and successes.

This module imports neither pandas nor matplotlib, so the simulator can use it.

Examples
--------
The simulator's call, from plain counts keyed by arm name:

>>> rows = table2_rows("R_u", pulls={"SC": 44, "ND": 240},
...                    successes={"SC": 18, "ND": 146}, total=480)
>>> [(r.arm, r.n, r.successes, r.success_rate_pct, r.chosen_rate_pct) for r in rows]
[('SC', 44, 18, 40.9, 9.2), ('ND', 240, 146, 60.8, 50.0)]
>>> round(rows[1].success_rate, 4), rows[1].chosen_rate
(0.6083, 0.5)

From an interaction table:

>>> from speechbandit.analysis.interaction_table import InteractionTable
>>> log = [{"arm": "SC", "phase": "cold_start", "condition": "R_u", "R_u": 1},
...        {"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 0},
...        {"arm": "ND", "phase": "bandit", "condition": "R_u", "R_u": 1}]
>>> for row in table2_from_log(InteractionTable.from_rows(log)):
...     print(row.arm, row.cold_n, row.cold_successes, row.n, row.successes,
...           row.success_rate_pct, row.chosen_rate_pct)
SC 1 1 2 1 50.0 66.7
ND 0 0 1 1 100.0 33.3
"""

from __future__ import annotations

import csv
import math
import numbers
from collections.abc import Mapping, Sequence
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import attrs

from ..checks import check_text, number
from ..errors import InvalidArgumentError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .interaction_table import InteractionTable

__all__ = [
    "TABLE2_COLUMNS",
    "Table2Row",
    "percent",
    "table2_from_log",
    "table2_csv",
    "table2_latex",
    "table2_markdown",
    "table2_rows",
]

#: The CSV header of :func:`table2_csv`, in order.
TABLE2_COLUMNS: Final = (
    "condition",
    "arm",
    "cold_n",
    "cold_successes",
    "n",
    "successes",
    "success_rate_pct",
    "chosen_rate_pct",
    "mean_reward",
)
#: How the tables name the study's signals; any other signal is shown by its name.
SIGNAL_LABELS: Final[Mapping[str, str]] = {
    "R_u": "user rating",
    "R_c": "conversation closure",
    "R_t": ">= 2 turns",
}
_TEX_LABELS: Final[Mapping[str, str]] = {**SIGNAL_LABELS, "R_t": r"$\geq$2 turns"}
_COUNT = number(integer=True, low=0)
_REAL = number(low=0)


def percent(part: float, whole: int) -> float | None:
    """``100 * part / whole`` to one decimal, rounded half up exactly (``None`` if ``whole == 0``).

    Examples
    --------
    >>> percent(114, 480), percent(1, 8), percent(0, 0)
    (23.8, 12.5, None)
    """
    part = _REAL("part", part)
    whole = int(_COUNT("whole", whole))
    if part > whole:
        raise InvalidArgumentError(f"need 0 <= part <= whole, got {part:g} of {whole}")
    if whole == 0:
        return None
    tenths = math.floor(Fraction(part) * 1000 / whole + Fraction(1, 2))
    return tenths / 10


def _n(value: object) -> int:
    return int(_COUNT("n", value))


def _pulls(value: object) -> int:
    return int(_COUNT("pulls", value))


def _total(value: object) -> int:
    return int(_COUNT("total", value))


def _cold_n(value: object) -> int:
    return int(_COUNT("cold_n", value))


def _replications(value: object) -> int:
    return int(_COUNT("replications", value))


def _successes(value: object) -> float | int:
    real = _REAL("successes", value)
    if isinstance(value, numbers.Integral) or real.is_integer():
        return int(real)
    return real


@attrs.frozen
class Table2Row:
    """One line of Table 2: an arm under one condition (units: see the module docstring).

    Parameters
    ----------
    condition : str
        The signal the policy learnt from (``"R_u"``, ``"liked"``, ...).
    arm : str
        The arm's name.
    n : int
        Trials scored under the condition's signal.
    successes : int or float
        Sum of those trials' rewards, ``0 <= successes <= n``.
    pulls : int
        Interactions that played the arm, scored or not (``pulls >= n``).
    total : int
        All the condition's interactions, every arm (``total >= pulls``).
    cold_n : int
        The same as ``n`` over the cold-start phase only.
    cold_successes : float
        The same as ``successes`` over the cold-start phase only.
    replications : int
        How many replications the counts are summed over (1 for a log).
    """

    condition: str = attrs.field(validator=lambda _, __, v: check_text("condition", v))
    arm: str = attrs.field(validator=lambda _, __, v: check_text("arm", v))
    n: int = attrs.field(converter=_n)
    successes: float = attrs.field(converter=_successes)
    pulls: int = attrs.field(converter=_pulls)
    total: int = attrs.field(converter=_total)
    cold_n: int = attrs.field(default=0, converter=_cold_n)
    cold_successes: float = attrs.field(default=0, converter=_successes)
    replications: int = attrs.field(default=1, converter=_replications)

    def __attrs_post_init__(self) -> None:
        where = f"Table 2 row {self.condition}/{self.arm}"
        if self.successes > self.n:
            raise InvalidArgumentError(f"{where}: successes {self.successes} > n {self.n}")
        if self.cold_successes > self.cold_n:
            raise InvalidArgumentError(
                f"{where}: cold_successes {self.cold_successes} > cold_n {self.cold_n}"
            )
        if self.n > self.pulls:
            raise InvalidArgumentError(f"{where}: n {self.n} > pulls {self.pulls}")
        if self.cold_n > self.n:
            raise InvalidArgumentError(f"{where}: cold_n {self.cold_n} > n {self.n}")
        if self.pulls > self.total:
            raise InvalidArgumentError(f"{where}: pulls {self.pulls} > total {self.total}")
        if self.replications < 1:
            raise InvalidArgumentError(f"{where}: replications must be >= 1")

    @property
    def success_rate(self) -> float | None:
        """``successes / n``, a fraction in [0, 1]; ``None`` when ``n == 0``."""
        return self.successes / self.n if self.n else None

    @property
    def mean_reward(self) -> float | None:
        """The mean reward per scored trial, ``successes / n`` (the success rate of a 0/1
        signal; of a graded or composite one, its mean in [0, 1]); ``None`` when ``n == 0``."""
        return self.success_rate

    @property
    def chosen_rate(self) -> float | None:
        """``pulls / total``, a fraction in [0, 1]; ``None`` when ``total == 0``."""
        return self.pulls / self.total if self.total else None

    @property
    def success_rate_pct(self) -> float | None:
        """The success rate in percent, one decimal, rounded half up (the paper's column)."""
        return percent(self.successes, self.n)

    @property
    def chosen_rate_pct(self) -> float | None:
        """The chosen rate in percent, one decimal, rounded half up (the paper's column)."""
        return percent(self.pulls, self.total)

    def as_dict(self) -> dict[str, Any]:
        """Every field and both rates (fractions), JSON-ready."""
        return {
            **attrs.asdict(self),
            "success_rate": self.success_rate,
            "chosen_rate": self.chosen_rate,
        }


def _arm_key(key: object, where: str) -> str:
    name = getattr(key, "name", key)
    if not isinstance(name, str) or not name:
        raise InvalidArgumentError(f"{where}: arm keys must be arm names or arms, got {key!r}")
    return name


def _by_name(mapping: Mapping[Any, Any] | None, where: str) -> dict[str, Any]:
    if mapping is None:
        return {}
    if not isinstance(mapping, Mapping):
        raise InvalidArgumentError(f"{where!r} must be a mapping keyed by arm name")
    return {_arm_key(key, where): value for key, value in mapping.items()}


def table2_rows(
    condition: str,
    pulls: Mapping[Any, int],
    successes: Mapping[Any, float],
    *,
    total: int | None = None,
    scored: Mapping[Any, int] | None = None,
    cold_n: Mapping[Any, int] | None = None,
    cold_successes: Mapping[Any, float] | None = None,
    replications: int = 1,
) -> list[Table2Row]:
    """Table 2 rows from plain per-arm counts (what the simulator has), in ``pulls``' order.

    Parameters
    ----------
    condition : str
        The signal learnt from (the rows' ``condition``).
    pulls : Mapping[str, int]
        Interactions per arm, keyed by arm name (an ``Arm`` key is read by its name).
    successes : Mapping[str, float]
        Sum of the rewards per arm (arms missing here have none).
    total : int, optional
        All interactions of the condition (default: the sum of ``pulls``).
    scored : Mapping[str, int], optional
        Scored trials per arm (default: every pull was scored).
    cold_n, cold_successes : Mapping[str, ...], optional
        The cold-start phase's scored trials and successes per arm (default 0).
    replications : int
        How many replications the counts are summed over.

    Examples
    --------
    Two replications of 10 decisions, with one pull of ``b`` unscored:

    >>> rows = table2_rows("R_c", {"a": 12, "b": 8}, {"a": 6, "b": 2},
    ...                    scored={"a": 12, "b": 7}, replications=2)
    >>> [(r.arm, r.n, r.success_rate_pct, r.chosen_rate, r.pulls / r.replications)
    ...  for r in rows]
    [('a', 12, 50.0, 0.6, 6.0), ('b', 7, 28.6, 0.4, 4.0)]
    """
    check_text("condition", condition)
    pulled = _by_name(pulls, "pulls")
    wins = _by_name(successes, "successes")
    trials = _by_name(scored, "scored") if scored is not None else dict(pulled)
    cold = _by_name(cold_n, "cold_n")
    cold_wins = _by_name(cold_successes, "cold_successes")
    for name, mapping in (
        ("successes", wins),
        ("scored", trials),
        ("cold_n", cold),
        ("cold_successes", cold_wins),
    ):
        unknown = sorted(set(mapping) - set(pulled))
        if unknown:
            raise InvalidArgumentError(f"{name!r} names arms that 'pulls' lacks: {unknown}")
    counts = {arm: _COUNT(f"pulls[{arm!r}]", value) for arm, value in pulled.items()}
    whole = sum(counts.values()) if total is None else _COUNT("total", total)
    return [
        Table2Row(
            condition=condition,
            arm=arm,
            n=trials.get(arm, 0),
            successes=wins.get(arm, 0),
            pulls=counts[arm],
            total=whole,
            cold_n=cold.get(arm, 0),
            cold_successes=cold_wins.get(arm, 0),
            replications=replications,
        )
        for arm in counts
    ]


def table2_from_log(table: InteractionTable) -> list[Table2Row]:
    """Table 2 of a log: one row per learnt condition present and per arm of the table.

    Every condition but ``uniform`` is scored under its own signal, over all of its
    rows (cold start included); the arms are the table's, in its order.
    """
    rows: list[Table2Row] = []
    for condition in table.conditions:
        if condition == "uniform":
            continue
        data = table.select(condition=condition)
        pulls = dict.fromkeys(table.arm_names, 0)
        scored = dict.fromkeys(table.arm_names, 0)
        wins: dict[str, float] = dict.fromkeys(table.arm_names, 0)
        cold = dict.fromkeys(table.arm_names, 0)
        cold_wins: dict[str, float] = dict.fromkeys(table.arm_names, 0)
        for row in data:
            pulls[row.arm] += 1
            score = row.outcome(condition)
            if score is None:
                continue
            scored[row.arm] += 1
            wins[row.arm] += score
            if row.phase == "cold_start":
                cold[row.arm] += 1
                cold_wins[row.arm] += score
        rows += table2_rows(
            condition,
            pulls,
            wins,
            total=len(data),
            scored=scored,
            cold_n=cold,
            cold_successes=cold_wins,
        )
    return rows


def _fmt(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


def _number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:g}"


def _cells(row: Table2Row) -> list[str]:
    return [
        row.condition,
        row.arm,
        _number(row.cold_n),
        _number(row.cold_successes),
        _number(row.n),
        _number(row.successes),
        _fmt(row.success_rate_pct),
        _fmt(row.chosen_rate_pct),
    ]


def _csv_cells(row: Table2Row) -> list[str]:
    rate = row.success_rate
    return [*_cells(row), "" if rate is None else f"{rate:.4f}"]


def table2_csv(rows: Sequence[Table2Row], path: str | Path) -> None:
    """Write Table 2 as CSV with the columns of :data:`TABLE2_COLUMNS`."""
    with open(Path(path), "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(TABLE2_COLUMNS)
        writer.writerows(_csv_cells(r) for r in rows)


def _groups(rows: Sequence[Table2Row]) -> dict[str, list[list[str]]]:
    groups: dict[str, list[list[str]]] = {}
    for row in rows:
        groups.setdefault(row.condition, []).append(_cells(row)[1:])
    return groups


def signal_title(signal: str) -> str:
    """``"R_u (user rating)"`` for the study's signals, the name itself for any other."""
    label = SIGNAL_LABELS.get(signal)
    return signal if label is None else f"{signal} ({label})"


def markdown_table(title: str, header: Sequence[str], body: Sequence[Sequence[str]]) -> str:
    """A bold title and a Markdown table whose columns after the first are right-aligned."""
    lines = [f"**{title}**", "", "| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|")
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines) + "\n"


#: Table 2's column heads as the Markdown tables and the report print them.
TABLE2_HEADER: Final = ("Arm", "cold n", "cold succ.", "n", "succ.", "succ. rate %", "chos. rate %")


def table2_markdown(rows: Sequence[Table2Row]) -> str:
    """Table 2 as Markdown, one table per condition.

    Examples
    --------
    >>> row = Table2Row("R_u", "SC", n=44, successes=18, pulls=44, total=480,
    ...                 cold_n=5, cold_successes=3)
    >>> print(table2_markdown([row]))
    **R_u (user rating)**
    <BLANKLINE>
    | Arm | cold n | cold succ. | n | succ. | succ. rate % | chos. rate % |
    |---|---:|---:|---:|---:|---:|---:|
    | SC | 5 | 3 | 44 | 18 | 40.9 | 9.2 |
    <BLANKLINE>
    """
    return "\n".join(
        markdown_table(signal_title(c), TABLE2_HEADER, body) for c, body in _groups(rows).items()
    )


def tex(text: str) -> str:
    """Escape ``_``, ``%``, ``&`` and ``#`` for LaTeX."""
    for char in ("_", "%", "&", "#"):
        text = text.replace(char, "\\" + char)
    return text


def latex_tables(
    groups: Mapping[str, Sequence[Sequence[str]]], head: list[str], caption: str
) -> str:
    """A booktabs table with one tabular per group (key: the signal), laid out as in the paper."""
    out = [r"% requires \usepackage{booktabs}", r"\begin{table}[t]", r"\centering"]
    out.append(r"\caption{" + caption + "}")
    for key, body in groups.items():
        label = _TEX_LABELS.get(key)
        title = f"${key}$ ({label})" if label is not None else tex(key)
        out += [
            r"\begin{tabular}{l" + "c" * (len(body[0]) - 1) + "}",
            r"\toprule",
            rf"\multicolumn{{{len(body[0])}}}{{c}}{{{title}}} \\",
            *head,
            r"\midrule",
        ]
        out += [" & ".join(tex(c) for c in cells) + r" \\" for cells in body]
        out += [r"\bottomrule", r"\end{tabular}", r"\medskip", ""]
    out.append(r"\end{table}")
    return "\n".join(out) + "\n"


def table2_latex(rows: Sequence[Table2Row]) -> str:
    """Table 2 as LaTeX (booktabs), one tabular per condition, laid out as in the paper."""
    head = [
        r"& \multicolumn{2}{c}{Cold start} & \multicolumn{4}{c}{All data} \\",
        r"\cmidrule(lr){2-3} \cmidrule(lr){4-7}",
        r"Arm & $n$ & succ. & $n$ & succ. & succ. rate \% & chos. rate \% \\",
    ]
    return latex_tables(_groups(rows), head, "Descriptive statistics by reward condition and arm.")
