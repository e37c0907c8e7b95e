"""Figures of a deployment, as PNG and SVG (matplotlib, extra ``plot``).

* :func:`plot_posteriors`: each arm's posterior Beta density after half and
  after all of a condition's data, one panel per condition (the paper's Figure 4);
* :func:`plot_cumulative_reward`: cumulative reward of Thompson sampling against
  uniform sampling, one panel per reward (Figure A1);
* :func:`plot_arm_share`: each arm's share of the choices so far, over time.

Figures are drawn on :class:`matplotlib.figure.Figure` objects without pyplot,
so no global backend is changed.  Each function takes a path *stem* and writes
``stem.png`` and ``stem.svg``, returning both paths.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from .._extras import require
from ..errors import InvalidArgumentError
from .interaction_table import REWARD_SIGNALS, InteractionTable
from .posterior import posterior_summary

__all__ = ["plot_arm_share", "plot_cumulative_reward", "plot_posteriors"]

_LABELS = {
    "R_u": "R_u (user rating)",
    "R_c": "R_c (conversation closure)",
    "R_t": "R_t (>= 2 turns)",
    "uniform": "uniform sampling",
}


def _figure(panels: int) -> tuple[Any, list[Any]]:
    figure_module = require("matplotlib.figure", "plot")
    figure = figure_module.Figure(figsize=(4.2 * panels, 3.4), layout="constrained")
    axes = figure.subplots(1, panels, squeeze=False)[0]
    return figure, list(axes)


def _save(figure: Any, stem: str | Path) -> list[Path]:
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = [stem.with_suffix(".png"), stem.with_suffix(".svg")]
    figure.savefig(paths[0], dpi=120)
    figure.savefig(paths[1], metadata={"Date": None})
    return paths


def _colours(arms: Sequence[str]) -> dict[str, Any]:
    cm = require("matplotlib", "plot").colormaps["tab10"]
    return {arm: cm(i % 10) for i, arm in enumerate(arms)}


def plot_posteriors(table: InteractionTable, stem: str | Path) -> list[Path]:
    """Posterior densities per arm at half (dashed) and all (solid) of each condition's data."""
    conditions = [c for c in REWARD_SIGNALS if c in table.conditions]
    if not conditions:
        raise InvalidArgumentError("no Thompson-sampling condition to plot posteriors of")
    figure, axes = _figure(len(conditions))
    colours = _colours(table.arm_names)
    grid = np.linspace(0.0, 1.0, 401)
    for ax, condition in zip(axes, conditions, strict=True):
        for fraction, style in ((0.5, "--"), (1.0, "-")):
            summary = posterior_summary(table, condition, fraction=fraction)
            for arm in summary.arms:
                density = stats.beta.pdf(grid, arm.posterior.alpha, arm.posterior.beta)
                ax.plot(
                    grid,
                    density,
                    style,
                    color=colours[arm.arm],
                    label=arm.arm if fraction == 1.0 else None,
                    linewidth=1.4,
                )
        ax.set_title(_LABELS[condition])
        ax.set_xlabel("success probability")
        ax.set_ylabel("posterior density")
        ax.set_xlim(0, 1)
    axes[-1].legend(title="arm (dashed: half the data)", fontsize="small")
    return _save(figure, stem)


def plot_cumulative_reward(table: InteractionTable, stem: str | Path) -> list[Path]:
    """Cumulative reward of Thompson sampling (per condition) against uniform sampling."""
    uniform = table.select(condition="uniform")
    signals = [
        s
        for s in REWARD_SIGNALS
        if s in table.conditions or any(r.rewards[s] is not None for r in uniform)
    ]
    if not signals:
        raise InvalidArgumentError("no reward to plot the cumulative reward of")
    figure, axes = _figure(len(signals))
    for ax, signal in zip(axes, signals, strict=True):
        for condition, label in ((signal, "Thompson sampling"), ("uniform", "uniform sampling")):
            scores = [
                r.rewards[signal]
                for r in table.select(condition=condition)
                if r.rewards[signal] is not None
            ]
            if scores:
                steps = np.arange(1, len(scores) + 1)
                ax.plot(steps, np.cumsum(np.array(scores, dtype=np.float64)), label=label)
        ax.set_title(_LABELS[signal])
        ax.set_xlabel("interaction")
        ax.set_ylabel("cumulative reward")
        ax.legend(fontsize="small")
    return _save(figure, stem)


def plot_arm_share(table: InteractionTable, stem: str | Path) -> list[Path]:
    """Each arm's share of the choices so far, per condition."""
    conditions = table.conditions
    if not conditions:
        raise InvalidArgumentError("the table is empty")
    figure, axes = _figure(len(conditions))
    colours = _colours(table.arm_names)
    for ax, condition in zip(axes, conditions, strict=True):
        rows = table.select(condition=condition)
        steps = np.arange(1, len(rows) + 1)
        for arm in table.arm_names:
            chosen = np.array([row.arm == arm for row in rows], dtype=np.float64)
            ax.plot(steps, np.cumsum(chosen) / steps, color=colours[arm], label=arm)
        ax.set_title(_LABELS[condition])
        ax.set_xlabel("interaction")
        ax.set_ylabel("share chosen so far")
        ax.set_ylim(0, 1)
    axes[-1].legend(title="arm", fontsize="small")
    return _save(figure, stem)
