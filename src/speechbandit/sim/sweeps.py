"""Sweeps: a grid of study designs simulated at once, on Dask, into one tidy table.

A *design* is one policy, reward, environment, forgetting factor, cold start
(``pulls_per_arm``), number of rounds and seed. :func:`sweep` simulates every
design of the grid (``replications`` times each, through
:func:`~speechbandit.sim.simulate`) and answers, per design:

* ``regret_mean`` and ``regret_quantile`` (``x`` = the quantile): the total
  expected regret of a replication;
* ``reward_mean``: the total reward of a replication;
* ``p_best_most_chosen``: the share of replications whose most-played arm
  over the whole run is the true best arm (a tie counts as a share);
* ``p_best_found`` (``x`` = the visitor number t): the same share over the
  first t visitors, every ``curve_every`` visitors: the chance that the robot's
  favourite style after t visitors is the best one;
* ``rounds_to_share`` (``x`` = the share): the first visitor at which that share
  of the replications plays the best arm (NaN when it never does).

The table is *tidy*: one row per design and statistic (and ``x``), with the
columns of :data:`SWEEP_COLUMNS`. Each design's randomness comes from its
``seed`` alone, so the table is the same whatever runs it: this process
(``scheduler="serial"``), a local Dask cluster (the default), or an existing
one (``scheduler="tcp://host:8786"``), of any size. Dask is the ``sweep`` extra.

Examples
--------
>>> from speechbandit.sim import sweep
>>> result = sweep(reward=["R_u", "R_t"], forgetting=[1.0, 0.9], replications=100,
...                seeds=[1], scheduler="serial")
>>> len(result.designs)
4
>>> round(result.value("p_best_most_chosen", reward="R_u", forgetting=1.0), 2)
0.7
"""

from __future__ import annotations

import itertools
import logging
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import attrs
import numpy as np

from .._extras import require
from .._toml import parse_toml
from ..arms import Arm
from ..checks import check_choice, number
from ..errors import InvalidArgumentError, UnavailableError
from ..paper import REWARDS
from ..policies import policy_kinds
from ..policies._registry import init_parameters, policy_tags
from .contextual import CONTEXTUAL_POLICY_NAMES
from .environments import (
    DriftingEnvironment,
    Environment,
    paper_contextual_environment,
    paper_environment,
)
from .runner import MAX_DECISIONS, runnable_kinds, simulate
from .sweep_results import SWEEP_COLUMNS, Design, SweepResult
from .sweep_results import wrap_label as wrap_label

__all__ = [
    "MAX_DESIGNS",
    "MAX_SWEEP_DECISIONS",
    "SWEEP_COLUMNS",
    "SWEEP_ENVIRONMENTS",
    "Design",
    "SweepResult",
    "load_sweep",
    "sweep",
    "sweep_environment",
]

#: The environments a sweep can name, for each of the paper's rewards.
SWEEP_ENVIRONMENTS: Final = ("paper", "paper-thompson", "paper-contextual", "paper-drift")
#: The environments with contexts (where "best arm" is judged per context).
CONTEXTUAL_ENVIRONMENTS: Final = ("paper-contextual",)
_COUNT: Final = number(integer=True, low=0)
_POSITIVE: Final = number(integer=True, low=1)
_SEED: Final = number(integer=True, low=0, high=2**63)
_FORGETTING: Final = number(low=0.0, high=1.0, low_open=True)
_FRACTION: Final = number(low=0.0, high=1.0)
_SHARE: Final = number(low=0.0, high=1.0, low_open=True)
Progress = Callable[[float], None]


#: The most designs (the product of the grid's axes' lengths) one sweep runs.
MAX_DESIGNS: Final = 10_000
#: The most decisions (designs x replications x decisions per replication) one sweep makes.
MAX_SWEEP_DECISIONS: Final = 10**11


def sweep_environment(reward: str, environment: str, total_rounds: int) -> Environment:
    """The environment a sweep names, for one of the paper's rewards.

    ``"paper"``: the uniform-sampling table's rates (unbiased);
    ``"paper-thompson"``: the Thompson-sampling table's; ``"paper-contextual"``:
    the paper's GLM effects over :data:`~speechbandit.sim.DEFAULT_CONTEXT_MIX`;
    ``"paper-drift"``: the Thompson table's rates (weekdays) switching to the
    uniform table's (holidays) halfway through the run's ``total_rounds``.
    """
    check_choice("reward", reward, REWARDS)
    check_choice("environment", environment, SWEEP_ENVIRONMENTS)
    if environment == "paper":
        return paper_environment(reward, "uniform")
    if environment == "paper-thompson":
        return paper_environment(reward, "thompson")
    if environment == "paper-contextual":
        return paper_contextual_environment(reward)
    weekday, holiday = paper_environment(reward, "thompson"), paper_environment(reward, "uniform")
    before: dict[Arm | str, float] = {name: p for name, p in weekday.rates.items()}
    after: dict[Arm | str, float] = {name: p for name, p in holiday.rates.items()}
    return DriftingEnvironment(before, after, start=total_rounds // 2)


def _axis(name: str, values: object) -> tuple[Any, ...]:
    """One grid axis, checked: a non-empty list of valid values (a lone value is a list of one)."""
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        values = [values]
    items = list(values)
    if not items:
        raise InvalidArgumentError(f"{name!r} must list at least one value")
    checked: list[Any] = []
    for item in items:
        if name == "policy":
            checked.append(check_choice(name, item, runnable_kinds()))
        elif name == "reward":
            checked.append(check_choice(name, item, REWARDS))
        elif name == "environment":
            checked.append(check_choice(name, item, SWEEP_ENVIRONMENTS))
        elif name == "forgetting":
            checked.append(float(_FORGETTING(name, item)))
        elif name in ("pulls_per_arm", "rounds"):
            checked.append(int(_COUNT(name, item)))
        elif name == "seeds":
            checked.append(int(_SEED(name, item)))
        elif name == "quantiles":
            checked.append(float(_FRACTION(name, item)))
        elif name == "shares":
            checked.append(float(_SHARE(name, item)))
        else:  # pragma: no cover - the callers pass known names only
            raise AssertionError(name)
    if len(set(checked)) != len(checked):
        raise InvalidArgumentError(f"{name!r} lists a value twice: {items!r}")
    return tuple(checked)


def _forgets(kind: str) -> bool:
    """Whether the kind takes a forgetting factor (the forgetting axis applies to it)."""
    cls = policy_kinds()[kind]
    return policy_tags(cls).forgetting and "forgetting" in init_parameters(cls)


def _designs(axes: Mapping[str, tuple[Any, ...]]) -> list[Design]:
    designs: list[Design] = []
    seen: set[Design] = set()
    for policy, reward, environment, forgetting, pulls, rounds, seed in itertools.product(
        axes["policy"],
        axes["reward"],
        axes["environment"],
        axes["forgetting"],
        axes["pulls_per_arm"],
        axes["rounds"],
        axes["seeds"],
    ):
        design = Design(
            policy,
            reward,
            environment,
            forgetting if _forgets(policy) else None,
            pulls,
            rounds,
            seed,
        )
        if design not in seen:  # policies without forgetting appear once
            seen.add(design)
            designs.append(design)
    for design in designs:
        if 6 * design.pulls_per_arm + design.rounds < 1:
            raise InvalidArgumentError("a design needs at least one decision (rounds or pulls)")
        if (
            design.policy in CONTEXTUAL_POLICY_NAMES
            and design.environment not in CONTEXTUAL_ENVIRONMENTS
        ):
            raise InvalidArgumentError(
                f"the contextual policy {design.policy!r} needs an environment with contexts "
                f"({', '.join(CONTEXTUAL_ENVIRONMENTS)}), not {design.environment!r}"
            )
    return designs


@attrs.frozen
class _Cell:
    """What a worker needs for one design (picklable)."""

    design: Design
    replications: int
    quantiles: tuple[float, ...]
    shares: tuple[float, ...]
    curve_every: int


def _tie_shared_share(counts: np.ndarray, best: int) -> float:
    """Share of rows whose largest count is the best arm's; a tie of m arms counts 1/m."""
    top = counts.max(axis=1, keepdims=True)
    leaders = counts == top
    return float((leaders[:, best] / leaders.sum(axis=1)).mean())


def _per_context(counts: np.ndarray, bests: np.ndarray, shares: np.ndarray) -> float:
    """``_tie_shared_share`` against each context's best arm, weighted by the context mix."""
    return float(
        sum(w * _tie_shared_share(counts, int(b)) for b, w in zip(bests, shares, strict=True))
    )


def _context_table(environment: Environment) -> tuple[np.ndarray, np.ndarray]:
    """Every context's best arm and its share of the visitors (a contextual environment)."""
    from .contextual import _table, _table_probabilities, spec_from_environment

    table = _table(environment, spec_from_environment(environment), None)
    probabilities = _table_probabilities(environment, table)
    return probabilities.argmax(axis=1), np.asarray(table.shares, dtype=np.float64)


def _wilson(successes: np.ndarray, n: int, z: float = 1.959963984540054) -> tuple[Any, Any]:
    """The 95 % Wilson interval of ``successes`` of ``n`` (elementwise)."""
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def _first(reached: np.ndarray) -> float:
    found = np.flatnonzero(reached)
    return float(found[0] + 1) if found.size else math.nan


def _evaluate(cell: _Cell) -> list[tuple[Any, ...]]:
    """Simulate one design and return its rows of the tidy table."""
    design = cell.design
    k = 6
    total = k * design.pulls_per_arm + design.rounds
    environment = sweep_environment(design.reward, design.environment, total)
    options: dict[str, Any] = {}
    if design.forgetting is not None:
        options["forgetting"] = design.forgetting
    result = simulate(
        design.policy,
        environment,
        rounds=design.rounds,
        pulls_per_arm=design.pulls_per_arm,
        replications=cell.replications,
        seed=design.seed,
        **options,
    )
    head = (*attrs.astuple(design), cell.replications)
    rows: list[tuple[Any, ...]] = []

    def add(statistic: str, x: float | None, value: float) -> None:
        rows.append((*head, statistic, x, float(value)))

    regret = result.regret.sum(axis=1)
    add("regret_mean", None, regret.mean())
    for q, value in zip(cell.quantiles, np.quantile(regret, cell.quantiles), strict=True):
        add("regret_quantile", q, value)
    add("reward_mean", None, result.mean_cumulative_reward)
    contextual = design.environment in CONTEXTUAL_ENVIRONMENTS
    best = int(np.argmax(result.mean_rates))
    if contextual:
        bests, weights = _context_table(environment)
    # P(correct choice): the arm with the best empirical rate at the end (what one would
    # pick after a study) is the best arm; ties shared. The only fair "found it" of uniform.
    pulls = result.counts.astype(np.float64)
    wins = np.zeros_like(pulls)
    seen = np.zeros_like(pulls)
    rows_index = np.repeat(np.arange(result.replications), result.chosen.shape[1])
    observed = result.observed.ravel().astype(np.float64)
    np.add.at(wins, (rows_index, result.chosen.ravel()), result.rewards.ravel() * observed)
    np.add.at(seen, (rows_index, result.chosen.ravel()), observed)
    empirical = np.where(seen > 0, wins / np.maximum(seen, 1.0), -1.0)
    if contextual:
        add("p_best_empirical", None, _per_context(empirical, bests, weights))
    else:
        add("p_best_empirical", None, _tie_shared_share(empirical, best))
    checkpoints = sorted({*range(cell.curve_every, total + 1, cell.curve_every), total})
    if design.policy == "uniform":
        pass  # its most-played arm is a coin toss: p_best_empirical answers for it
    elif design.policy in CONTEXTUAL_POLICY_NAMES:
        # The arm the final policy gives each context, against that context's best.
        learnt = result.learnt  # type: ignore[attr-defined]
        pairs = enumerate(zip(bests, weights, strict=True))
        right = [w * np.mean(learnt[:, c] == b) for c, (b, w) in pairs]
        add("p_best_most_chosen", None, float(sum(right)))
    else:
        one_hot = result.chosen[:, :, None] == np.arange(k, dtype=np.int16)
        cumulative = np.cumsum(one_hot, axis=1, dtype=np.int32)
        if contextual:  # one arm for every context: right for the contexts it is best for
            add("p_best_most_chosen", None, _per_context(result.counts, bests, weights))
            for t in checkpoints:
                add("p_best_found", t, _per_context(cumulative[:, t - 1, :], bests, weights))
        else:
            add("p_best_most_chosen", None, _tie_shared_share(result.counts, best))
            for t in checkpoints:
                add("p_best_found", t, _tie_shared_share(cumulative[:, t - 1, :], best))
    # Visitor t got the best arm (for their context): a share of the replications per t.
    hits = (result.regret <= 1e-12) if contextual else (result.chosen == best)
    played = hits.sum(axis=0).astype(np.float64)
    low, high = _wilson(played, result.replications)
    share = played / result.replications
    for s in cell.shares:
        add("rounds_to_share", s, _first(share >= s))
        # 95 % interval of that visitor: the first t whose interval's upper end reaches s
        # (the earliest the share may be reached) and whose lower end does (the latest).
        add("rounds_to_share_low", s, _first(high >= s))
        add("rounds_to_share_high", s, _first(low >= s))
    return rows


def sweep(
    *,
    policy: Iterable[str] | str = ("thompson",),
    reward: Iterable[str] | str = ("R_u",),
    environment: Iterable[str] | str = ("paper",),
    forgetting: Iterable[float] | float = (1.0,),
    pulls_per_arm: Iterable[int] | int = (5,),
    rounds: Iterable[int] | int = (450,),
    seeds: Iterable[int] | int = (0,),
    replications: int = 1000,
    quantiles: Iterable[float] = (0.05, 0.5, 0.95),
    shares: Iterable[float] = (0.5,),
    curve_every: int = 10,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> SweepResult:
    """Simulate every design of a grid and collect the answers in one tidy table.

    Parameters
    ----------
    policy, reward, environment, forgetting, pulls_per_arm, rounds, seeds
        The grid's axes (a lone value is an axis of one): policy kinds
        (every registered kind :func:`~speechbandit.sim.simulate` runs: a kind
        without a vectorized twin runs its policy one decision at a time; a
        contextual kind needs the ``"paper-contextual"`` environment), the
        paper's rewards, names from :data:`SWEEP_ENVIRONMENTS`, forgetting
        factors in (0, 1] (for the kinds that take ``forgetting``; the others
        run once), cold-start pulls per arm,
        rounds after the cold start, and seeds (each design runs once per seed).
    replications : int
        Replications of every design.
    quantiles : iterable of float
        The regret quantiles reported.
    shares : iterable of float
        For ``rounds_to_share``: shares of replications playing the best arm.
    curve_every : int
        The ``p_best_found`` curve's step, in visitors.
    scheduler : str or None
        ``None``: start a local Dask cluster (``workers`` processes on
        127.0.0.1, stopped afterwards); ``"tcp://host:8786"``: use that
        cluster (its workers need speechbandit installed); ``"serial"``: this
        process, no Dask.
    workers : int or None
        The local cluster's worker processes (default: the CPU count).
    progress : callable or None
        Called with the fraction of the grid done, in [0, 1].

    Returns
    -------
    SweepResult
        The same for the same arguments, whatever the scheduler and its size.
    """
    cells = _plan(
        policy=policy,
        reward=reward,
        environment=environment,
        forgetting=forgetting,
        pulls_per_arm=pulls_per_arm,
        rounds=rounds,
        seeds=seeds,
        replications=replications,
        quantiles=quantiles,
        shares=shares,
        curve_every=curve_every,
    )
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise InvalidArgumentError(
            "'scheduler' must be None, 'serial' or an address like tcp://host:8786, "
            f"got {scheduler!r}"
        )
    if workers is not None:
        workers = int(_POSITIVE("workers", workers))
    if progress is not None and not callable(progress):
        raise InvalidArgumentError(f"progress must be callable or None, got {progress!r}")
    if scheduler == "serial":
        results = []
        for i, cell in enumerate(cells):
            results.append(_evaluate(cell))
            if progress is not None:
                progress((i + 1) / len(cells))
    else:
        results = _on_dask(cells, scheduler, workers, progress)
    rows = tuple(row for cell_rows in results for row in cell_rows)
    return SweepResult(tuple(cell.design for cell in cells), rows)


def _plan(
    *,
    policy: Any = ("thompson",),
    reward: Any = ("R_u",),
    environment: Any = ("paper",),
    forgetting: Any = (1.0,),
    pulls_per_arm: Any = (5,),
    rounds: Any = (450,),
    seeds: Any = (0,),
    replications: Any = 1000,
    quantiles: Any = (0.05, 0.5, 0.95),
    shares: Any = (0.5,),
    curve_every: Any = 10,
) -> list[_Cell]:
    """Every cell of the grid, checked (the arguments of :func:`sweep` but the scheduler's)."""
    axes = {
        "policy": _axis("policy", policy),
        "reward": _axis("reward", reward),
        "environment": _axis("environment", environment),
        "forgetting": _axis("forgetting", forgetting),
        "pulls_per_arm": _axis("pulls_per_arm", pulls_per_arm),
        "rounds": _axis("rounds", rounds),
        "seeds": _axis("seeds", seeds),
    }
    count = int(_POSITIVE("replications", replications))
    qs = tuple(sorted(_axis("quantiles", quantiles)))
    ss = tuple(sorted(_axis("shares", shares)))
    step = int(_POSITIVE("curve_every", curve_every))
    size = math.prod(len(values) for values in axes.values())
    if size > MAX_DESIGNS:
        raise InvalidArgumentError(
            f"the grid has {size:,} designs (the product of its axes' lengths); one sweep runs "
            f"at most {MAX_DESIGNS:,}: split it into several sweeps"
        )
    designs = _designs(axes)
    for design in designs:
        if policy_tags(policy_kinds()[design.policy]).contextual:
            from .contextual import spec_from_environment

            total = 6 * design.pulls_per_arm + design.rounds
            try:
                spec_from_environment(sweep_environment(design.reward, design.environment, total))
            except InvalidArgumentError as exc:
                raise InvalidArgumentError(f"design {design.label()}: {exc}") from None
        decisions = count * (6 * design.pulls_per_arm + design.rounds)
        if decisions > MAX_DECISIONS:
            raise InvalidArgumentError(
                f"design {design.label()} needs {decisions:,} decisions (replications x "
                f"decisions per replication); one design simulates at most {MAX_DECISIONS:,}"
            )
    total_decisions = sum(count * (6 * d.pulls_per_arm + d.rounds) for d in designs)
    if total_decisions > MAX_SWEEP_DECISIONS:
        raise InvalidArgumentError(
            f"the grid needs {total_decisions:,} decisions in all (designs x replications x "
            f"decisions per replication); one sweep simulates at most {MAX_SWEEP_DECISIONS:,}: "
            "fewer designs, replications or rounds"
        )
    return [_Cell(design, count, qs, ss, step) for design in designs]


def _on_dask(
    cells: Sequence[_Cell], address: str | None, workers: int | None, progress: Progress | None
) -> list[list[tuple[Any, ...]]]:
    """Run the cells on a Dask cluster; the results in the cells' order."""
    distributed = require("distributed", "sweep")
    cluster = None
    try:
        if address is None:
            # Every listener on 127.0.0.1; the HTTP server on any free port (its default,
            # 8787 on every interface, clashes with any other cluster on the machine).
            cluster = distributed.LocalCluster(
                n_workers=workers or os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0",
                silence_logs=logging.ERROR,
            )
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(address, timeout="5s")
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        where = "a local Dask cluster" if address is None else f"the Dask scheduler at {address}"
        raise UnavailableError(
            f"cannot start or reach {where}: {exc}", component="scheduler"
        ) from exc
    try:
        futures = client.map(_evaluate, list(cells), pure=False)
        position = {future.key: i for i, future in enumerate(futures)}
        results: list[list[tuple[Any, ...]]] = [[] for _ in cells]
        done = 0
        for future in distributed.as_completed(futures):
            results[position[future.key]] = future.result()
            done += 1
            if progress is not None:
                progress(done / len(cells))
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# -- sweep.toml -------------------------------------------------------------------

_TABLES: Final[dict[str, frozenset[str]]] = {
    "grid": frozenset(
        {"policy", "reward", "environment", "forgetting", "pulls_per_arm", "rounds", "seeds"}
    ),
    "run": frozenset({"replications", "quantiles", "shares", "curve_every"}),
}


def load_sweep(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read ``sweep.toml`` into :func:`sweep`'s keyword arguments.

    Tables ``[grid]`` (the axes: ``policy``, ``reward``, ``environment``,
    ``forgetting``, ``pulls_per_arm``, ``rounds``, ``seeds``; each a list or a
    single value) and ``[run]`` (``replications``, ``quantiles``, ``shares``,
    ``curve_every``). Every problem is a ``ConfigError`` naming the file, the
    table and the key; nothing is simulated before the whole file is checked.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "sweep.toml").write_text('[grid]\\nforgetting = [1.0, 0.95]\\n'
    ...                                        '[run]\\nreplications = 200\\n')
    >>> load_sweep(folder / "sweep.toml")
    {'forgetting': (1.0, 0.95), 'replications': 200}
    >>> _ = (folder / "bad.toml").write_text('[grid]\\nforgeting = [0.9]\\n')
    >>> try:
    ...     load_sweep(folder / "bad.toml")
    ... except ValueError as error:  # a ConfigError
    ...     print(error)
    /...bad.toml: [grid] forgeting: unknown key; the keys are environment, forgetting, ...
    """
    from ..robot.config import ConfigError

    name = os.fspath(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read it: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{name}: not UTF-8 text (byte {exc.start})") from exc
    data = parse_toml(text, name=name, error=ConfigError)
    unknown_tables = sorted(set(data) - set(_TABLES))
    if unknown_tables:
        raise ConfigError(
            f"{name}: [{unknown_tables[0]}]: unknown table; the tables are [grid] and [run]"
        )
    arguments: dict[str, Any] = {}
    for table, keys in _TABLES.items():
        section = data.get(table, {})
        if not isinstance(section, dict):
            raise ConfigError(f"{name}: [{table}]: must be a table")
        for key, value in section.items():
            if key not in keys:
                raise ConfigError(
                    f"{name}: [{table}] {key}: unknown key; the keys are {', '.join(sorted(keys))}"
                )
            try:
                if key in ("replications", "curve_every"):
                    arguments[key] = int(_POSITIVE(key, value))
                else:
                    arguments[key] = _axis(key, value)
            except InvalidArgumentError as exc:
                raise ConfigError(f"{name}: [{table}] {key}: {exc}") from None
    try:
        _plan(**arguments)  # the grid as a whole: a design too large to simulate, say
    except InvalidArgumentError as exc:
        raise ConfigError(f"{name}: {exc}") from None
    return arguments
