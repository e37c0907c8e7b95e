"""The tidy table of a sweep: its designs, its rows, its statistics and its figures.

:func:`~speechbandit.sim.sweep` (in :mod:`speechbandit.sim.sweeps`, which plans and runs
the grid) returns a :class:`SweepResult`: one row per design and statistic, with the
columns of :data:`SWEEP_COLUMNS`, written as CSV or Parquet and drawn one figure per
question.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path
from typing import Any, Final

import attrs
import numpy as np

from .._extras import require
from ..checks import check_choice
from ..errors import InvalidArgumentError

__all__ = ["SWEEP_COLUMNS", "Design", "SweepResult"]

#: The columns of the tidy table, in order.
SWEEP_COLUMNS: Final = (
    "policy",
    "reward",
    "environment",
    "forgetting",
    "pulls_per_arm",
    "rounds",
    "seed",
    "replications",
    "statistic",
    "x",
    "value",
)
_DESIGN_KEYS: Final = SWEEP_COLUMNS[:7]


@attrs.frozen
class Design:
    """One cell of a sweep's grid. ``forgetting`` is None for policies without it."""

    policy: str
    reward: str
    environment: str
    forgetting: float | None
    pulls_per_arm: int
    rounds: int
    seed: int

    def label(self, *, seed: bool = False) -> str:
        """A short name for legends: ``"thompson R_u paper forgetting 0.99 n=5 T=450"``."""
        parts = [self.policy, self.reward, self.environment]
        if self.forgetting is not None:
            parts.append(f"forgetting {self.forgetting:g}")
        parts += [f"n={self.pulls_per_arm}", f"T={self.rounds}"]
        if seed:
            parts.append(f"seed {self.seed}")
        return " ".join(parts)

    def key(self) -> tuple[Any, ...]:
        """The design without its seed (what the figures average the seeds over)."""
        return attrs.astuple(self)[:-1]


@attrs.frozen(eq=False)
class SweepResult:
    """The tidy table of a sweep: one row per design and statistic (columns :data:`SWEEP_COLUMNS`).

    Attributes
    ----------
    designs : tuple of Design
        The grid, in order.
    rows : tuple of tuple
        The table, row by row, in the grid's order.
    """

    designs: tuple[Design, ...]
    rows: tuple[tuple[Any, ...], ...]

    def __repr__(self) -> str:
        return f"SweepResult(designs={len(self.designs)}, rows={len(self.rows)})"

    def records(self) -> list[dict[str, Any]]:
        """The rows as dicts keyed by column name."""
        return [dict(zip(SWEEP_COLUMNS, row, strict=True)) for row in self.rows]

    def select(self, statistic: str, **design: Any) -> list[dict[str, Any]]:
        """The rows of one statistic, for the designs matching ``design`` (column = value)."""
        unknown = sorted(set(design) - set(_DESIGN_KEYS))
        if unknown:
            raise InvalidArgumentError(
                f"unknown design column(s) {', '.join(unknown)}; they are {', '.join(_DESIGN_KEYS)}"
            )
        return [
            record
            for record in self.records()
            if record["statistic"] == statistic
            and all(record[key] == value for key, value in design.items())
        ]

    def value(self, statistic: str, x: float | None = None, **design: Any) -> float:
        """The mean over the matching designs (and seeds) of one statistic at ``x``."""
        values = [r["value"] for r in self.select(statistic, **design) if r["x"] == x]
        if not values:
            raise InvalidArgumentError(f"no {statistic!r} rows match {design!r} at x={x!r}")
        return float(np.mean(values))

    def csv_text(self) -> str:
        """The table as CSV (empty cells for None; floats written to round-trip exactly)."""
        stream = io.StringIO()
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(SWEEP_COLUMNS)
        for row in self.rows:
            writer.writerow(
                ["" if v is None else repr(v) if isinstance(v, float) else v for v in row]
            )
        return stream.getvalue()

    def to_csv(self, path: str | os.PathLike[str]) -> Path:
        """Write :meth:`csv_text` to ``path`` (replaced whole or not at all)."""
        from .results import _write_atomically

        target = Path(path)
        _write_atomically(target, self.csv_text())
        return target

    def to_parquet(self, path: str | os.PathLike[str]) -> Path:
        """Write the table as Parquet (needs ``pyarrow``, in the ``sweep`` extra)."""
        pa = require("pyarrow", "sweep")
        parquet = require("pyarrow.parquet", "sweep")
        columns = list(zip(*self.rows, strict=True)) if self.rows else [()] * len(SWEEP_COLUMNS)
        types = [pa.string()] * 3 + [pa.float64(), pa.int64(), pa.int64(), pa.int64()]
        types += [pa.int64(), pa.string(), pa.float64(), pa.float64()]
        table = pa.table(
            {
                name: pa.array(list(values), type=kind)
                for name, values, kind in zip(SWEEP_COLUMNS, columns, types, strict=True)
            }
        )
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        try:
            parquet.write_table(table, temporary)
            os.replace(temporary, target)
        finally:
            temporary.unlink(missing_ok=True)
        return target

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        figures: bool = True,
        format: str = "png",
        dpi: int = 150,
    ) -> list[Path]:
        """Write ``sweep.csv``, ``sweep.parquet`` (with pyarrow) and, with matplotlib and
        ``figures``, one PNG per question: ``p_best_found.png``, ``p_best_most_chosen.png``,
        ``regret.png`` and ``rounds_to_share.png``. Returns the paths written."""
        root = Path(directory)
        if root.exists() and not root.is_dir():
            raise InvalidArgumentError(f"{root} exists and is not a directory")
        written = [self.to_csv(root / "sweep.csv")]
        try:
            written.append(self.to_parquet(root / "sweep.parquet"))
        except ImportError:
            pass
        if figures:
            written += self.save_figures(root, format=format, dpi=dpi)
        return written

    def save_figures(
        self, directory: str | os.PathLike[str], *, format: str = "png", dpi: int = 150
    ) -> list[Path]:
        """Write one figure per question into ``directory`` (the ``plot`` extra), as
        ``format`` (``png``, ``pdf`` or ``svg``; ``dpi`` for PNG)."""
        from .results import FIGURE_FORMATS

        kind = check_choice("format", format, FIGURE_FORMATS)
        root = Path(directory)
        written = []
        if self._by_design("p_best_found"):
            written.append(self.plot_best_found(root / f"p_best_found.{kind}", dpi=dpi))
        if self._by_design("p_best_most_chosen"):
            written.append(
                self.plot_designs(
                    "p_best_most_chosen", root / f"p_best_most_chosen.{kind}", dpi=dpi
                )
            )
        written += [
            self.plot_designs("p_best_empirical", root / f"p_best_empirical.{kind}", dpi=dpi),
            self.plot_designs("regret_mean", root / f"regret.{kind}", dpi=dpi),
            self.plot_designs("rounds_to_share", root / f"rounds_to_share.{kind}", dpi=dpi),
        ]
        return written

    def _by_design(self, statistic: str) -> dict[tuple[Any, ...], dict[Any, list[float]]]:
        """Design (without seed) -> x -> the values of every seed."""
        index = {d: i for i, d in enumerate(SWEEP_COLUMNS)}
        grouped: dict[tuple[Any, ...], dict[Any, list[float]]] = {}
        for row in self.rows:
            if row[index["statistic"]] == statistic:
                key = tuple(row[: index["seed"]])
                grouped.setdefault(key, {}).setdefault(row[index["x"]], []).append(
                    row[index["value"]]
                )
        return grouped

    def _labels(self) -> dict[tuple[Any, ...], str]:
        """Readable design labels: only what varies across the sweep, in words."""
        keys = [design.key() for design in self.designs]
        # An axis varies if it takes two values (forgetting's None, for policies without it,
        # is no value of its own).
        varying = [
            i
            for i in range(len(keys[0]) if keys else 0)
            if len({k[i] for k in keys if k[i] is not None}) > 1
        ]
        names = {
            "thompson": "Thompson sampling",
            "uniform": "uniform sampling",
            "ucb1": "UCB1",
            "klucb": "KL-UCB",
            "logistic-thompson": "logistic Thompson (contextual)",
            "stratified-thompson": "stratified Thompson (contextual)",
            "linucb": "LinUCB (contextual)",
        }

        def words(i: int, value: Any) -> str:
            if i == 0:
                return names.get(value, str(value))
            if i == 2:
                return f"{value} environment"
            if i == 3:
                return "" if value is None else f"forgetting {value:g}"
            if i == 4:
                return f"{value} cold-start pulls/arm"
            if i == 5:
                return f"{value} visitors"
            return str(value)

        labels = {}
        for design in self.designs:
            key = design.key()
            parts = [words(i, key[i]) for i in (varying or [0])]
            labels[key] = ", ".join(p for p in parts if p) or names.get(design.policy, "design")
        return labels

    def plot_best_found(self, path: str | os.PathLike[str], *, dpi: int = 150) -> Path:
        """P(the most-played arm so far is the best arm) against visitors, a line per design
        (the mean over seeds), as PNG, PDF or SVG by ``path``'s suffix; a dotted target line
        at each share asked for ``rounds_to_share``. Needs the ``plot`` extra."""
        from ..analysis.figures import legend_outside
        from .results import _figure, _save_figure

        figure, axes = _figure(8.0, 5.5)
        labels = self._labels()
        for key, curve in self._by_design("p_best_found").items():
            xs = sorted(curve)
            axes.plot(xs, [float(np.mean(curve[x])) for x in xs], label=labels[key])
        axes.set_ylim(0, 1)
        axes.set_xlabel("visitors (cold start included)")
        axes.set_ylabel("P(most-played arm is the best arm)")
        axes.set_title("P(best arm found) by visitor, per design")
        targets = sorted({r[SWEEP_COLUMNS.index("x")] for r in self.rows
                          if r[SWEEP_COLUMNS.index("statistic")] == "rounds_to_share"})  # fmt: skip
        for target in targets:
            axes.axhline(target, color="black", linestyle=":", linewidth=1.0,
                         label=f"target share {target:g}")  # fmt: skip
        legend_outside(figure, [axes])
        axes.grid(alpha=0.3)
        return _save_figure(figure, path, dpi=dpi)

    def plot_designs(self, statistic: str, path: str | os.PathLike[str], *, dpi: int = 150) -> Path:
        """One horizontal bar per design (mean over seeds; for statistics with ``x``, one bar
        per design and ``x``), as PNG, PDF or SVG by ``path``'s suffix. A design that never
        reached its share is written "never reached", not drawn as an empty bar; the
        ``rounds_to_share`` bars carry their 95 % interval. Needs the ``plot`` extra."""
        from .results import _figure, _save_figure

        grouped = self._by_design(statistic)
        if not grouped:
            raise InvalidArgumentError(f"the sweep has no {statistic!r} rows")
        labels = self._labels()
        names: list[str] = []
        values: list[float] = []
        for key, by_x in grouped.items():
            for x, seeds in by_x.items():
                suffix = "" if x is None else f" (share {x:g})"
                names.append(labels[key] + suffix)
                finite = [s for s in seeds if not math.isnan(s)]
                values.append(float(np.mean(finite)) if finite else math.nan)
        errors = None
        open_ended: list[bool] = [False] * len(values)
        if statistic == "rounds_to_share":
            bounds = []
            for which in ("rounds_to_share_low", "rounds_to_share_high"):
                found = self._by_design(which)
                per = [found.get(k, {}) for k in grouped]
                bounds.append([float(np.nanmean(v)) if not all(map(math.isnan, v)) else math.nan
                               for by_x in per for v in by_x.values()])  # fmt: skip
            if all(len(b) == len(values) for b in bounds):
                open_ended = [
                    not math.isnan(v) and math.isnan(hi)
                    for v, hi in zip(values, bounds[1], strict=True)
                ]
                errors = np.array(
                    [[v - lo if not math.isnan(v) and not math.isnan(lo) else 0.0
                      for v, lo in zip(values, bounds[0], strict=True)],
                     [hi - v if not math.isnan(v) and not math.isnan(hi) else 0.0
                      for v, hi in zip(values, bounds[1], strict=True)]]
                )  # fmt: skip
        figure, axes = _figure(8.0, 1.8 + 0.4 * len(names))
        shown = [0.0 if math.isnan(v) else v for v in values]
        axes.barh(range(len(names)), shown, xerr=errors, capsize=3 if errors is not None else 0)
        for i, value in enumerate(values):
            if math.isnan(value):
                axes.text(0, i, "  never reached", va="center", ha="left", fontsize="small")
            elif open_ended[i]:
                axes.text(value, i, "  interval's end never reached", va="center",
                          ha="left", fontsize="x-small")  # fmt: skip
        if any(open_ended):  # room for the note beside the longest bar
            axes.set_xlim(0, 1.45 * max(v for v in shown if v > 0))
        axes.set_yticks(range(len(names)), [wrap_label(n) for n in names], fontsize="small")
        axes.invert_yaxis()
        axes.set_xlabel(_AXIS_LABELS.get(statistic, statistic.replace("_", " ")))
        axes.set_title(f"{statistic.replace('_', ' ')} per design (mean over seeds)")
        axes.grid(alpha=0.3, axis="x")
        return _save_figure(figure, path, dpi=dpi)


_AXIS_LABELS: Final = {
    "p_best_most_chosen": "P(most-chosen arm is the best arm; per context in a contextual world)",
    "p_best_empirical": "P(the arm with the best observed rate at the end is the best arm)",
    "regret_mean": "mean total regret per replication",
    "rounds_to_share": "first visitor at which that share of replications plays the best arm\n"
    "(error bar: 95 % interval)",
}


def wrap_label(text: str, width: int = 48) -> str:
    """A design label broken into lines for a figure's axis."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width)) or text
