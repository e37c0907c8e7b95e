"""What a simulation produced: per replication and round, and the paper's summaries of it.

:class:`SimulationResult` holds the raw arrays (chosen arm, reward, regret per
replication and round), final posteriors, and derives the paper's Table 2
layout, mean and quantile bands of cumulative reward and regret, CSV and
JSON files, and PNG figures (with the ``plot`` extra).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt

from .._deprecated import renamed_names
from .._extras import require
from ..analysis.table2 import Table2Row, table2_csv, table2_rows
from ..arms import Arm
from ..beta import Beta
from ..checks import number
from ..errors import InvalidArgumentError

__all__ = ["SimulationResult", "plot_simulated_arm_share", "plot_simulated_cumulative_reward"]

FloatArray = npt.NDArray[np.float64]
DEFAULT_QUANTILES = (0.05, 0.5, 0.95)
_QUANTILE = number(low=0.0, high=1.0)


def _quantile_label(q: float) -> str:
    return f"p{q * 100:g}".replace(".", "_")


def _check_quantiles(quantiles: Sequence[float]) -> tuple[float, ...]:
    if isinstance(quantiles, (str, bytes)) or not isinstance(quantiles, Sequence):
        raise InvalidArgumentError(f"quantiles must be a sequence of numbers, got {quantiles!r}")
    return tuple(_QUANTILE("quantiles", q) for q in quantiles)


def _write_atomically(path: Path, text: str) -> None:
    """Write ``text`` so that ``path`` holds either the old file or the whole new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(temporary, "w", encoding="utf-8", newline="") as stream:
            stream.write(text)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


@attrs.frozen(eq=False)
class SimulationResult:
    """Replications x rounds of one policy in one environment.

    Arrays are indexed ``[replication, round]``; rounds include the cold
    start. Arms are positions in :attr:`arms`.

    Attributes
    ----------
    chosen : ndarray of int16, shape (R, T)
        The arm played.
    rewards : ndarray of int8, shape (R, T)
        The reward earned (0 or 1), observed or not.
    observed : ndarray of bool, shape (R, T)
        Whether the visitor gave the reward (``missing`` in :func:`simulate`).
    regret : ndarray of float, shape (R, T)
        Expected regret of each decision: the best arm's success probability
        minus the chosen arm's, for that round and context.
    alpha, beta : ndarray of float, shape (R, K), or None
        Final Beta posteriors (Thompson sampling, or a policy with ``posterior``).
    mean_rates : ndarray of float, shape (K,)
        Each arm's success probability averaged over the rounds and contexts.
    seconds : float
        Simulation time (of the busiest worker; process start-up excluded).
    robots : int
        The robots the visitors were split between (visitor ``t`` met robot
        ``t % robots``).
    shared : bool
        Whether they learnt one policy together; separate robots keep no
        common posterior, so :attr:`alpha` and :attr:`beta` are None.
    """

    arms: tuple[Arm, ...]
    policy: str
    environment: str
    options: dict[str, Any]
    rounds: int
    pulls_per_arm: int
    delay: int
    missing: float
    seed: Any
    chunk_size: int
    workers: int
    chosen: npt.NDArray[np.int16]
    rewards: npt.NDArray[np.int8]
    observed: npt.NDArray[np.bool_]
    regret: FloatArray
    alpha: FloatArray | None
    beta: FloatArray | None
    mean_rates: FloatArray
    seconds: float
    robots: int = 1
    shared: bool = True

    def __repr__(self) -> str:
        return (
            f"SimulationResult(policy={self.policy!r}, replications={self.replications}, "
            f"rounds={self.total_rounds}, mean_cumulative_reward={self.mean_cumulative_reward:.2f})"
        )

    @property
    def cold_start(self) -> int:
        """Deprecated: :attr:`pulls_per_arm`."""
        warnings.warn(
            "SimulationResult.cold_start is deprecated; use pulls_per_arm",
            DeprecationWarning,
            stacklevel=2,
        )
        return self.pulls_per_arm

    # -- sizes and timing ----------------------------------------------------

    @property
    def replications(self) -> int:
        """R, the number of replications."""
        return int(self.chosen.shape[0])

    @property
    def total_rounds(self) -> int:
        """T, the decisions per replication (cold start included)."""
        return int(self.chosen.shape[1])

    @property
    def decisions(self) -> int:
        """R x T."""
        return int(self.chosen.size)

    @property
    def decisions_per_second(self) -> float:
        """Decisions simulated per second of simulation time."""
        return self.decisions / self.seconds if self.seconds > 0 else math.inf

    # -- per replication -----------------------------------------------------

    @property
    def counts(self) -> npt.NDArray[np.int64]:
        """Shape (R, K): how often each replication played each arm."""
        k = len(self.arms)
        offsets = np.arange(self.replications)[:, None] * k
        flat = np.bincount((self.chosen + offsets).ravel(), minlength=self.replications * k)
        return flat.reshape(self.replications, k).astype(np.int64)

    @property
    def successes(self) -> npt.NDArray[np.int64]:
        """Shape (R, K): the rewards each replication earned with each arm."""
        k = len(self.arms)
        offsets = np.arange(self.replications)[:, None] * k
        flat = np.bincount(
            (self.chosen + offsets).ravel(),
            weights=self.rewards.ravel().astype(np.float64),
            minlength=self.replications * k,
        )
        return flat.reshape(self.replications, k).round().astype(np.int64)

    @property
    def cumulative_reward(self) -> npt.NDArray[np.int64]:
        """Shape (R, T): rewards earned up to and including each round."""
        return np.cumsum(self.rewards, axis=1, dtype=np.int64)

    @property
    def cumulative_regret(self) -> FloatArray:
        """Shape (R, T): expected regret up to and including each round."""
        return np.cumsum(self.regret, axis=1)

    def posteriors(self, replication: int) -> dict[str, Beta]:
        """The final posteriors of one replication, by arm name."""
        if self.alpha is None or self.beta is None:
            if not self.shared and self.robots > 1:
                raise InvalidArgumentError(
                    f"the {self.robots} robots kept separate posteriors, so there is no one "
                    "posterior to return"
                )
            raise InvalidArgumentError(f"policy {self.policy!r} keeps no Beta posteriors")
        index = int(
            number(integer=True, low=0, high=self.replications - 1)("replication", replication)
        )
        return {
            arm.name: Beta(float(a), float(b))
            for arm, a, b in zip(self.arms, self.alpha[index], self.beta[index], strict=True)
        }

    # -- summaries -----------------------------------------------------------

    @property
    def mean_cumulative_reward(self) -> float:
        """The total reward of a replication, averaged over replications."""
        return float(self.rewards.sum(dtype=np.int64)) / self.replications

    @property
    def mean_regret(self) -> float:
        """The total expected regret of a replication, averaged over replications."""
        return float(self.regret.sum(axis=1).mean())

    @property
    def chosen_rate(self) -> dict[str, float]:
        """Arm name -> share of all rounds of all replications it was played."""
        totals = np.bincount(self.chosen.ravel(), minlength=len(self.arms)) / self.decisions
        return {arm.name: float(v) for arm, v in zip(self.arms, totals, strict=True)}

    @property
    def best_arm(self) -> str:
        """The environment's true best arm (highest mean success probability)."""
        return self.arms[int(np.argmax(self.mean_rates))].name

    @property
    def most_chosen_arm(self) -> str:
        """The arm played most often over all rounds and replications."""
        totals = np.bincount(self.chosen.ravel(), minlength=len(self.arms))
        return self.arms[int(np.argmax(totals))].name

    @property
    def cold_rounds(self) -> npt.NDArray[np.bool_]:
        """Shape (T,): whether round ``t`` was a cold-start pull (of the robot it met)."""
        k, n = len(self.arms), (1 if self.shared else self.robots)
        own = np.arange(self.total_rounds) // n  # the visitor's place in its robot's queue
        return np.asarray(own < k * self.pulls_per_arm)

    def _per_arm(self, weights: npt.NDArray[Any] | None, rounds: Any = None) -> list[float]:
        chosen = self.chosen if rounds is None else self.chosen[:, rounds]
        if weights is not None and rounds is not None:
            weights = weights[:, rounds]
        totals = np.bincount(
            chosen.ravel(),
            weights=None if weights is None else weights.ravel().astype(np.float64),
            minlength=len(self.arms),
        )
        return [float(v) for v in totals]

    def table(self, condition: str = "simulated") -> list[Table2Row]:
        """The paper's Table 2, summed over the replications: one :class:`Table2Row` per arm.

        The row type and its units are the analysis's
        (:mod:`speechbandit.analysis.table2`): ``n`` counts the scored trials
        (rewards the visitors gave), ``pulls`` every play, ``total`` every
        decision of every replication; ``success_rate`` and ``chosen_rate``
        are fractions, ``*_pct`` the paper's percentages. Divide a count by
        ``replications`` for one average replication.

        Parameters
        ----------
        condition : str
            The rows' condition (the reward the policy learnt from).

        Examples
        --------
        >>> from speechbandit.sim import BernoulliEnvironment, simulate
        >>> result = simulate("uniform", BernoulliEnvironment({"a": 0.5, "b": 0.5}),
        ...                   rounds=100, replications=50, seed=1)
        >>> [row.arm for row in result.table()]
        ['a', 'b']
        >>> sum(row.pulls for row in result.table()) == result.decisions
        True
        >>> round(sum(row.chosen_rate for row in result.table()), 6)
        1.0
        """
        names = [arm.name for arm in self.arms]
        scored_rewards = np.where(self.observed, self.rewards, 0)
        cold = self.cold_rounds
        return table2_rows(
            condition,
            dict(zip(names, [int(v) for v in self._per_arm(None)], strict=True)),
            dict(zip(names, self._per_arm(scored_rewards), strict=True)),
            total=self.decisions,
            scored=dict(zip(names, [int(v) for v in self._per_arm(self.observed)], strict=True)),
            cold_n=dict(
                zip(names, [int(v) for v in self._per_arm(self.observed, cold)], strict=True)
            ),
            cold_successes=dict(zip(names, self._per_arm(scored_rewards, cold), strict=True)),
            replications=self.replications,
        )

    def bands(self, quantiles: Sequence[float] = DEFAULT_QUANTILES) -> dict[str, FloatArray]:
        """Per round: mean and quantiles over replications of cumulative reward and regret.

        Keys: ``round`` (1-based), ``cumulative_reward_mean``,
        ``cumulative_reward_p5`` ... (one per quantile, ``p2_5`` for 0.025),
        and the same for ``cumulative_regret``.
        """
        qs = _check_quantiles(quantiles)
        result: dict[str, FloatArray] = {
            "round": np.arange(1, self.total_rounds + 1, dtype=np.float64)
        }
        for name, values in (
            ("cumulative_reward", self.cumulative_reward.astype(np.float64)),
            ("cumulative_regret", self.cumulative_regret),
        ):
            result[f"{name}_mean"] = values.mean(axis=0)
            if qs:
                for q, row in zip(qs, np.quantile(values, qs, axis=0), strict=True):
                    result[f"{name}_{_quantile_label(q)}"] = row
        return result

    def arm_share(self) -> FloatArray:
        """Shape (T, K): the share of replications playing each arm in each round."""
        k = len(self.arms)
        shares = np.empty((self.total_rounds, k))
        for i in range(k):
            shares[:, i] = (self.chosen == i).mean(axis=0)
        return shares

    def summary(self) -> dict[str, Any]:
        """The headline numbers, JSON-ready."""
        return {
            "policy": self.policy,
            "environment": self.environment,
            "options": dict(self.options),
            "replications": self.replications,
            "rounds": self.rounds,
            "pulls_per_arm": self.pulls_per_arm,
            "robots": self.robots,
            "shared": self.shared,
            "total_rounds": self.total_rounds,
            "delay": self.delay,
            "missing": self.missing,
            "seed": self.seed if isinstance(self.seed, int) else None,
            "chunk_size": self.chunk_size,
            "workers": self.workers,
            "mean_cumulative_reward": self.mean_cumulative_reward,
            "mean_regret": self.mean_regret,
            "chosen_rate": self.chosen_rate,
            "best_arm": self.best_arm,
            "most_chosen_arm": self.most_chosen_arm,
            "true_rates": {
                arm.name: float(p) for arm, p in zip(self.arms, self.mean_rates, strict=True)
            },
            "table": [row.as_dict() for row in self.table()],
            "decisions": self.decisions,
            "seconds": self.seconds,
            "decisions_per_second": self.decisions_per_second,
        }

    # -- files ---------------------------------------------------------------

    def table_csv(self, condition: str = "simulated") -> str:
        """:meth:`table` as CSV text, in the analysis's Table 2 columns (``TABLE2_COLUMNS``)."""
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "table2.csv"
            table2_csv(self.table(condition), path)
            return path.read_text(encoding="utf-8")

    def bands_csv(self, quantiles: Sequence[float] = DEFAULT_QUANTILES) -> str:
        """:meth:`bands` as CSV text, one line per round."""
        bands = self.bands(quantiles)
        stream = io.StringIO()
        writer = csv.writer(stream, lineterminator="\n")
        writer.writerow(list(bands))
        columns = list(bands.values())
        for t in range(self.total_rounds):
            writer.writerow(
                [int(columns[0][t])] + [f"{float(column[t]):.6g}" for column in columns[1:]]
            )
        return stream.getvalue()

    def save(self, directory: str | os.PathLike[str], *, figures: bool = True) -> list[Path]:
        """Write ``summary.json``, ``table.csv``, ``bands.csv``, ``bands.json`` and, if
        ``figures``, ``cumulative_reward.png`` and ``arm_share.png`` (the ``plot`` extra).

        Every file is replaced whole or not at all. Returns the paths written.
        """
        root = Path(directory)
        if root.exists() and not root.is_dir():
            raise InvalidArgumentError(f"{root} exists and is not a directory")
        written = []
        for name, text in (
            ("summary.json", json.dumps(self.summary(), indent=2) + "\n"),
            ("table.csv", self.table_csv()),
            ("bands.csv", self.bands_csv()),
            ("bands.json", json.dumps({k: v.tolist() for k, v in self.bands().items()}) + "\n"),
        ):
            _write_atomically(root / name, text)
            written.append(root / name)
        if figures:
            written.append(
                plot_simulated_cumulative_reward(
                    {self.policy: self}, root / "cumulative_reward.png"
                )
            )
            written.append(plot_simulated_arm_share(self, root / "arm_share.png"))
        return written


def _figure(width: float, height: float) -> tuple[Any, Any]:
    """A matplotlib figure on the Agg canvas: no pyplot, no global backend change.

    The one figure style of the report, simulate and sweep: constrained layout, so a
    legend placed outside the data (``legend_outside``) and wrapped titles keep their room.
    """
    figure_module = require("matplotlib.figure", "plot")
    agg = require("matplotlib.backends.backend_agg", "plot")
    figure = figure_module.Figure(figsize=(width, height), dpi=100, layout="constrained")
    agg.FigureCanvasAgg(figure)
    return figure, figure.add_subplot(1, 1, 1)


#: The formats a simulation or sweep figure is written in (by the path's suffix).
FIGURE_FORMATS: Final = ("png", "pdf", "svg")


def _save_figure(figure: Any, path: str | os.PathLike[str], *, dpi: int = 150) -> Path:
    """Write ``figure`` in the format of ``path``'s suffix (.png, .pdf or .svg), whole or not
    at all; text kept as text in SVG, TrueType fonts in PDF, no creation date."""
    target = Path(path)
    kind = target.suffix.lstrip(".").lower() or "png"
    if kind not in FIGURE_FORMATS:
        raise InvalidArgumentError(
            f"a figure is written as {', '.join(FIGURE_FORMATS)}; got {target.name!r}"
        )
    dpi = int(number(integer=True, low=10, high=2400)("dpi", dpi))
    matplotlib = require("matplotlib", "plot")
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.with_name(f".{target.name}.tmp.{kind}")
    metadata = {"svg": {"Date": None}, "pdf": {"CreationDate": None}}.get(kind, {})
    try:
        with matplotlib.rc_context({"svg.fonttype": "none", "pdf.fonttype": 42}):
            figure.savefig(temporary, format=kind, dpi=dpi, metadata=metadata)
        os.replace(temporary, target)
    finally:
        temporary.unlink(missing_ok=True)
    return target


def plot_simulated_cumulative_reward(
    results: Mapping[str, SimulationResult] | Sequence[SimulationResult],
    path: str | os.PathLike[str],
    *,
    band: tuple[float, float] = (0.05, 0.95),
    dpi: int = 150,
) -> Path:
    """Each policy's mean cumulative reward per round, with a quantile band (PNG, PDF or
    SVG by ``path``'s suffix; ``dpi`` for PNG).

    ``results`` maps a label to a result (or is a list, labelled by policy).
    Needs the ``plot`` extra (matplotlib).
    """
    if isinstance(results, Mapping):
        labelled = list(results.items())
    elif isinstance(results, Sequence) and not isinstance(results, (str, bytes)):
        labelled = [(r.policy if isinstance(r, SimulationResult) else "?", r) for r in results]
    else:
        raise InvalidArgumentError(
            f"results must be a mapping or a list of results, got {results!r}"
        )
    if not labelled or not all(isinstance(r, SimulationResult) for _, r in labelled):
        raise InvalidArgumentError(
            "plot_simulated_cumulative_reward needs at least one SimulationResult"
        )
    low, high = _check_quantiles(band) if len(band) == 2 else (None, None)
    if low is None or high is None or not low < high:
        raise InvalidArgumentError(
            f"band must be two quantiles (low, high), low < high, got {band!r}"
        )
    figure, axes = _figure(7.0, 4.5)
    for label, result in labelled:
        bands = result.bands((low, high))
        x = bands["round"]
        line = axes.plot(x, bands["cumulative_reward_mean"], label=str(label))[0]
        axes.fill_between(
            x,
            bands[f"cumulative_reward_{_quantile_label(low)}"],
            bands[f"cumulative_reward_{_quantile_label(high)}"],
            color=line.get_color(),
            alpha=0.2,
            linewidth=0,
        )
    axes.set_xlabel("round (cold start included)")
    axes.set_ylabel("cumulative reward")
    axes.set_title(f"Mean cumulative reward, {low:.0%}-{high:.0%} band")
    from ..analysis.figures import legend_outside

    legend_outside(figure, [axes])
    axes.grid(alpha=0.3)
    return _save_figure(figure, path, dpi=dpi)


def plot_simulated_arm_share(
    result: SimulationResult, path: str | os.PathLike[str], *, dpi: int = 150
) -> Path:
    """The share of replications playing each arm, round by round, stacked (PNG, PDF or
    SVG by ``path``'s suffix).

    Needs the ``plot`` extra (matplotlib).
    """
    if not isinstance(result, SimulationResult):
        raise InvalidArgumentError(
            f"plot_simulated_arm_share needs a SimulationResult, got {result!r}"
        )
    shares = result.arm_share()
    figure, axes = _figure(7.0, 4.5)
    x = np.arange(1, result.total_rounds + 1)
    axes.stackplot(x, shares.T, labels=[arm.name for arm in result.arms])
    axes.set_xlim(1, result.total_rounds)
    axes.set_ylim(0, 1)
    axes.set_xlabel("round (cold start included)")
    axes.set_ylabel("share of replications")
    axes.set_title(f"Arm share over time ({result.policy})")
    from ..analysis.figures import legend_outside

    legend_outside(figure, [axes], title="arm")
    return _save_figure(figure, path, dpi=dpi)


__getattr__ = renamed_names(
    __name__,
    globals(),
    {
        "plot_arm_share": "plot_simulated_arm_share",
        "plot_cumulative_reward": "plot_simulated_cumulative_reward",
    },
)
