"""Figures of a deployment, for a paper: 300 dpi PNG, PDF and SVG (matplotlib, extra ``plot``).

* :func:`plot_posteriors`: each arm's posterior Beta density after half and
  after all of a condition's data, one panel per condition side by side (the
  paper's Figure 4, with as many panels as the log has learnt conditions);
* :func:`plot_cumulative_reward`: cumulative reward of each condition's policy
  against uniform sampling, one panel per reward (Figure A1).  Uniform sampling
  is the logged uniform condition where the log has one; otherwise its expected
  cumulative reward, ``t`` times the mean of the arms' success rates estimated
  from the condition's own data (dashed), so the baseline the caption names is
  always drawn;
* :func:`plot_arm_share`: each arm's share of the choices so far, per condition.

Every panel's title names the condition (the signal learnt from) and, where
the log records it (:attr:`InteractionTable.policies`: a ledger store does),
the policy and its forgetting factor.  Figures are drawn on
:class:`matplotlib.figure.Figure` objects without pyplot, so no global backend
is changed.  Each function takes a path *stem* and writes ``stem.<format>`` for
every format asked for (default PNG, PDF and SVG, PNG at 300 dpi), returning
the paths in that order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from .._extras import require
from ..checks import check_choice, number
from ..errors import InvalidArgumentError
from .interaction_table import InteractionTable
from .posterior import arm_counts
from .table2 import signal_title

__all__ = [
    "DEFAULT_DPI",
    "DEFAULT_FORMATS",
    "FORMATS",
    "check_formats",
    "plot_arm_share",
    "plot_cumulative_reward",
    "plot_posteriors",
]

#: The formats a figure can be written in.
FORMATS: Final = ("png", "pdf", "svg")
#: What the report writes unless told otherwise.
DEFAULT_FORMATS: Final = FORMATS
#: Dots per inch of the raster (PNG) figures.
DEFAULT_DPI: Final = 300
_DPI = number(integer=True, low=10, high=2400)
_MAX_COLUMNS = 3


def check_formats(formats: str | Sequence[str]) -> tuple[str, ...]:
    """``formats`` as a tuple of known figure formats (``"png,pdf"`` is read as two)."""
    if isinstance(formats, str):
        formats = [f.strip() for f in formats.split(",") if f.strip()]
    if isinstance(formats, (bytes, bytearray)) or not isinstance(formats, Sequence):
        raise InvalidArgumentError(f"'format' must be one or more of {', '.join(FORMATS)}")
    checked = tuple(
        check_choice("format", str(f).lower() if isinstance(f, str) else f, FORMATS)
        for f in formats
    )
    if not checked:
        raise InvalidArgumentError(f"'format' must name at least one of {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(checked))


def _figure(panels: int) -> tuple[Any, list[Any]]:
    figure_module = require("matplotlib.figure", "plot")
    columns = min(panels, _MAX_COLUMNS)
    rows = math.ceil(panels / columns)
    figure = figure_module.Figure(figsize=(4.4 * columns, 3.6 * rows), layout="constrained")
    axes = list(figure.subplots(rows, columns, squeeze=False).ravel())
    for extra in axes[panels:]:
        extra.set_visible(False)
    return figure, axes[:panels]


def _save(figure: Any, stem: str | Path, formats: str | Sequence[str], dpi: int) -> list[Path]:
    kinds = check_formats(formats)
    resolution = int(_DPI("dpi", dpi))
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    matplotlib = require("matplotlib", "plot")
    # Text stays text (editable, searchable) in SVG, and PDFs embed TrueType fonts, as
    # journals ask; rc_context restores the settings afterwards.
    with matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
        for kind in kinds:
            path = stem.with_name(f"{stem.name}.{kind}")
            # No creation date in the vector files, so the same log gives the same bytes.
            metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(kind, {})
            figure.savefig(path, dpi=resolution, metadata=metadata)
            paths.append(path)
    return paths


def wrap_title(text: str, width: int = 42) -> str:
    """``text`` broken into lines of at most ``width`` characters (long fleet or policy
    labels would otherwise run past their panel and be cut)."""
    import textwrap

    return "\n".join(
        "\n".join(textwrap.wrap(line, width, break_long_words=True) or [""])
        for line in text.split("\n")
    )


def legend_outside(figure: Any, axes: Sequence[Any], *, title: str | None = None) -> None:
    """One legend for the whole figure, below the panels, outside the data."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            if not label.startswith("_"):
                seen.setdefault(label, handle)
    if seen:
        # As many entries per row as the figure's width holds (about 45 characters a panel).
        panels = len({round(ax.get_position().x0, 3) for ax in axes if ax.get_visible()}) or 1
        labels = [wrap_title(label, 60) for label in seen]
        widths = [max(map(len, label.splitlines())) + 6 for label in labels]
        columns, budget = 1, 45 * panels
        while columns < min(len(labels), 6) and sum(sorted(widths)[-(columns + 1) :]) <= budget:
            columns += 1
        figure.legend(
            list(seen.values()),
            labels,
            loc="outside lower center",
            ncols=columns,
            title=title,
            fontsize="small",
            frameon=False,
        )


def _colours(arms: Sequence[str]) -> dict[str, Any]:
    cm = require("matplotlib", "plot").colormaps["tab10"]
    return {arm: cm(i % 10) for i, arm in enumerate(arms)}


def _title(table: InteractionTable, condition: str) -> str:
    """The condition, and the policy that chose its arms where the log says."""
    name = (
        "uniform sampling" if condition == "uniform" else f"learnt from {signal_title(condition)}"
    )
    policy = table.policies.get(condition)
    return wrap_title(name if policy is None else f"{name}\n{policy}")


def plot_posteriors(
    table: InteractionTable,
    stem: str | Path,
    *,
    format: str | Sequence[str] = DEFAULT_FORMATS,
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Posterior densities per arm at half (dashed) and all (solid) of each condition's data.

    One panel per learnt condition, side by side (up to three per row).
    """
    from scipy import stats

    conditions = list(table.learnt_conditions)
    if not conditions:
        raise InvalidArgumentError("no learnt condition to plot posteriors of")
    check_formats(format)
    figure, axes = _figure(len(conditions))
    colours = _colours(table.arm_names)
    grid = np.linspace(0.0, 1.0, 401)
    for ax, condition in zip(axes, conditions, strict=True):
        data = table.select(condition=condition)
        for fraction, style in ((0.5, "--"), (1.0, "-")):
            # The Beta(1, 1) posteriors of the first `fraction` of the rows, as
            # posterior_summary has them (without its P(best) and regret, not drawn here).
            cut = max(1, math.ceil(fraction * len(data)))
            counts = arm_counts(InteractionTable(data[:cut]), condition, table.arm_names)
            for arm, (n, s) in counts.items():
                density = stats.beta.pdf(grid, 1.0 + s, 1.0 + n - s)
                ax.plot(
                    grid,
                    density,
                    style,
                    color=colours[arm],
                    label=arm if fraction == 1.0 else None,
                    linewidth=1.4,
                )
        ax.set_title(_title(table, condition), fontsize="medium")
        ax.set_xlabel(f"success probability of {condition}")
        ax.set_ylabel("posterior density")
        ax.set_xlim(0, 1)
    legend_outside(figure, axes, title="arm (dashed: after half the data, solid: all)")
    return _save(figure, stem, format, dpi)


def _expected_uniform(table: InteractionTable, signal: str, condition: str) -> float:
    """Mean over the arms of the posterior-mean success rate (Beta(1, 1)) in a condition."""
    counts = arm_counts(table.select(condition=condition), signal, table.arm_names)
    return float(np.mean([(s + 1.0) / (n + 2.0) for n, s in counts.values()]))


def plot_cumulative_reward(
    table: InteractionTable,
    stem: str | Path,
    *,
    format: str | Sequence[str] = DEFAULT_FORMATS,
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Cumulative reward of each condition's policy against uniform sampling, per reward.

    Uniform sampling is the logged uniform condition scored under the reward where
    there is one, and otherwise its expected cumulative reward (dashed).
    """
    check_formats(format)
    uniform = table.select(condition="uniform")
    scored_uniform = set(uniform.scored_signals())
    signals = [s for s in table.signals if s in table.learnt_conditions or s in scored_uniform]
    if not signals:
        raise InvalidArgumentError("no reward to plot the cumulative reward of")
    figure, axes = _figure(len(signals))
    for ax, signal in zip(axes, signals, strict=True):
        policy = table.policies.get(signal, "Thompson sampling")
        learnt = [
            score
            for r in table.select(condition=signal)
            if (score := r.outcome(signal)) is not None
        ]
        if learnt:
            steps = np.arange(1, len(learnt) + 1)
            ax.plot(steps, np.cumsum(np.array(learnt, dtype=np.float64)), label=policy)
        logged = [score for r in uniform if (score := r.outcome(signal)) is not None]
        if logged:
            steps = np.arange(1, len(logged) + 1)
            ax.plot(
                steps,
                np.cumsum(np.array(logged, dtype=np.float64)),
                label="uniform sampling (logged)",
            )
            rate = float(np.mean(logged))
        elif learnt:
            rate = _expected_uniform(table, signal, signal)
            steps = np.arange(1, len(learnt) + 1)
            ax.plot(
                steps,
                rate * steps,
                "--",
                color="grey",
                label="uniform sampling (expected from the arms' rates)",
            )
        if logged or learnt:
            # What uniform sampling at this rate gives 95 % of the time (binomial band).
            horizon = np.arange(1, max(len(logged), len(learnt)) + 1)
            spread = 1.96 * np.sqrt(horizon * rate * (1.0 - rate))
            ax.fill_between(
                horizon,
                rate * horizon - spread,
                rate * horizon + spread,
                color="grey",
                alpha=0.2,
                linewidth=0,
                label="uniform sampling, 95 % band",
            )
        ax.set_title(wrap_title(signal_title(signal)), fontsize="medium")
        ax.set_xlabel("interaction")
        ax.set_ylabel(f"cumulative reward ({signal})")
    legend_outside(figure, axes)
    return _save(figure, stem, format, dpi)


def plot_arm_share(
    table: InteractionTable,
    stem: str | Path,
    *,
    format: str | Sequence[str] = DEFAULT_FORMATS,
    dpi: int = DEFAULT_DPI,
) -> list[Path]:
    """Each arm's share of the choices so far, one panel per condition side by side."""
    conditions = table.conditions
    if not conditions:
        raise InvalidArgumentError("the table is empty")
    check_formats(format)
    figure, axes = _figure(len(conditions))
    colours = _colours(table.arm_names)
    for ax, condition in zip(axes, conditions, strict=True):
        rows = table.select(condition=condition)
        steps = np.arange(1, len(rows) + 1)
        for arm in table.arm_names:
            chosen = np.array([row.arm == arm for row in rows], dtype=np.float64)
            ax.plot(steps, np.cumsum(chosen) / steps, color=colours[arm], label=arm)
        ax.set_title(_title(table, condition), fontsize="medium")
        ax.set_xlabel("interaction")
        ax.set_ylabel("share chosen so far")
        ax.set_ylim(0, 1)
    legend_outside(figure, axes, title="arm")
    return _save(figure, stem, format, dpi)
