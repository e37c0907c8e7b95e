"""The contextual policies, vectorised: every replication of a chunk advances one visitor at a time.

``simulate("logistic-thompson" | "stratified-thompson" | "linucb", environment)``
lands here. Each replication's state lives in arrays (a mean and covariance
per arm for logistic Thompson sampling, wins and losses per stratum and arm
for stratified Thompson sampling, ``A^-1`` and ``b`` per arm for LinUCB), and
one round of all replications is a handful of array operations. The maths is
the one-decision-at-a-time classes' (:class:`~speechbandit.LogisticThompson`,
:class:`~speechbandit.StratifiedThompson`, :class:`~speechbandit.LinUCB`); the
random streams differ, so the two agree in distribution, not draw for draw.

The environment must have contexts (a :class:`ContextualEnvironment` such as
:func:`paper_contextual_environment`). The policy sees the variables of its
``spec`` (by default one built from the environment's mix: ``True``/``False``
levels become ``"yes"``/``"no"``); a spec variable the environment lacks is
always missing.

Examples
--------
>>> from speechbandit.sim import paper_contextual_environment, simulate
>>> env = paper_contextual_environment("R_u")
>>> result = simulate("logistic-thompson", env, rounds=200, replications=40, seed=1)
>>> result.regret.shape
(40, 230)
>>> 0.0 < result.share_best < 1.0
True
>>> row = result.learnt_policy()[0]
>>> sorted(row)
['agreement', 'best_arm', 'context', 'learnt', 'learnt_arm', 'share']
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Callable, Hashable, Mapping, Sequence
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt

from ..arms import Arm
from ..context import Categorical, ContextSpec
from ..errors import InvalidArgumentError
from ..policies import LinUCB, LogisticThompson, StratifiedThompson
from ._chunks import run_chunks
from .environments import Environment
from .results import SimulationResult

__all__ = ["CONTEXTUAL_POLICY_NAMES", "ContextualSimulationResult", "spec_from_environment"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
Progress = Callable[[float], None]

#: The contextual policies the runner vectorises.
CONTEXTUAL_POLICY_NAMES: Final = ("logistic-thompson", "stratified-thompson", "linucb")
_PROGRESS_EVERY: Final = 16
_NEWTON_STEPS: Final = 14


@attrs.frozen(eq=False)
class ContextualSimulationResult(SimulationResult):
    """A :class:`SimulationResult` with what context adds.

    Attributes
    ----------
    optimal : ndarray of bool, shape (R, T)
        Whether the visitor got the best arm for their context.
    contexts : tuple of dict
        Every context of the environment (feature -> level, ``True``/``False``
        written ``"yes"``/``"no"``), in a fixed order.
    context_shares : ndarray of float, shape (C,)
        How often each context occurs.
    context_best : ndarray of int, shape (C,)
        Each context's best arm (a position in :attr:`arms`).
    learnt : ndarray of int16, shape (R, C)
        The arm each replication's final policy would give each context
        (the greedy choice under its final estimates).
    """

    optimal: npt.NDArray[np.bool_] = attrs.field(kw_only=True)
    contexts: tuple[dict[str, Any], ...] = attrs.field(kw_only=True)
    context_shares: FloatArray = attrs.field(kw_only=True)
    context_best: npt.NDArray[np.intp] = attrs.field(kw_only=True)
    learnt: npt.NDArray[np.int16] = attrs.field(kw_only=True)

    @property
    def share_best(self) -> float:
        """The share of all visitors (cold start included) who got their context's best arm."""
        return float(self.optimal.mean())

    def learnt_policy(self) -> list[dict[str, Any]]:
        """Per context: its share of visitors, its best arm, and the arm the policy learnt.

        ``learnt`` is the share of replications whose final policy gives each
        arm to the context; ``learnt_arm`` the most common, ``agreement`` the
        share of replications that learnt the best arm.
        """
        rows = []
        k = len(self.arms)
        for c, context in enumerate(self.contexts):
            counts = np.bincount(self.learnt[:, c], minlength=k) / self.replications
            rows.append(
                {
                    "context": dict(context),
                    "share": float(self.context_shares[c]),
                    "best_arm": self.arms[int(self.context_best[c])].name,
                    "learnt_arm": self.arms[int(counts.argmax())].name,
                    "agreement": float(counts[int(self.context_best[c])]),
                    "learnt": {
                        arm.name: float(v) for arm, v in zip(self.arms, counts, strict=True)
                    },
                }
            )
        return rows

    def summary(self) -> dict[str, Any]:
        """The headline numbers, JSON-ready, with the share of best arms and the learnt policy."""
        out = super().summary()
        out["share_best_arm"] = self.share_best
        out["learnt_policy"] = [
            {**row, "context": {f: _plain_level(v) for f, v in row["context"].items()}}
            for row in self.learnt_policy()
        ]
        return out


def _plain_level(value: Any) -> Any:
    return value if isinstance(value, (str, int, float, bool)) or value is None else str(value)


def _level_name(level: Hashable) -> str:
    if level is True:
        return "yes"
    if level is False:
        return "no"
    return str(level)


def spec_from_environment(environment: Environment) -> ContextSpec:
    """The :class:`ContextSpec` of an environment's context mix (levels in its order).

    Examples
    --------
    >>> from speechbandit.sim import paper_contextual_environment
    >>> from speechbandit.context import PAPER_CONTEXT
    >>> spec_from_environment(paper_contextual_environment()) == PAPER_CONTEXT
    True
    """
    mix = _mix(environment)
    return ContextSpec(
        {f: tuple(_level_name(level) for level in levels) for f, levels in mix.items()}
    )


def _mix(environment: Environment) -> dict[str, dict[Hashable, float]]:
    mix = getattr(environment, "mix", None)
    if not isinstance(mix, Mapping) or not mix:
        raise InvalidArgumentError(
            "a contextual policy needs an environment with contexts (a ContextualEnvironment, "
            f"such as paper_contextual_environment()), got {environment!r}"
        )
    return {f: dict(levels) for f, levels in mix.items()}


# -- the table of contexts -----------------------------------------------------


@attrs.frozen(eq=False)
class _Table:
    """Every context the environment can draw, as the policy sees it."""

    features: tuple[str, ...]
    radix: tuple[int, ...]
    labels: tuple[dict[str, Any], ...]
    shares: FloatArray
    design: FloatArray  # (C, d)
    strata: IntArray  # (C,), -1 if the policy has no strata


def _table(environment: Environment, spec: ContextSpec, by: Sequence[str] | None) -> _Table:
    mix = _mix(environment)
    features = tuple(mix)
    radix = tuple(len(mix[f]) for f in features)
    labels, shares, rows, strata = [], [], [], []
    by_sizes = [len(spec.levels(name)) for name in by] if by else []
    for combo in itertools.product(*(range(n) for n in radix)):
        label = {f: list(mix[f])[i] for f, i in zip(features, combo, strict=True)}
        share = math.prod(float(mix[f][label[f]]) for f in features)
        seen = {f: _level_name(v) for f, v in label.items() if f in spec.names}
        labels.append({f: _level_name(v) for f, v in label.items()})
        shares.append(share)
        rows.append(spec.encode(seen))
        if by:
            indices = spec.level_indices(seen)
            row = 0
            for name, size in zip(by, by_sizes, strict=True):
                level = indices[spec.names.index(name)]
                if level is None:
                    raise InvalidArgumentError(
                        f"the policy stratifies by {name!r}, which the environment does not give"
                    )
                row = row * size + level
            strata.append(row)
        else:
            strata.append(-1)
    return _Table(
        features,
        radix,
        tuple(labels),
        np.array(shares),
        np.array(rows),
        np.array(strata, dtype=np.intp),
    )


# -- the vectorised policies ---------------------------------------------------


def _expit(x: FloatArray) -> FloatArray:
    from scipy import special

    out: FloatArray = special.expit(x)
    return out


class _Logistic:
    """LogisticThompson per replication: block 0 the shared weights, block a + 1 arm a's."""

    def __init__(
        self, size: int, k: int, d: int, rng: np.random.Generator, options: dict[str, Any]
    ):
        self.rng, self.k, self.d = rng, k, d
        self.full = options["covariance"] == "full"
        self.exploration = float(options["exploration"])
        self.forgetting = float(options["forgetting"])
        shared = np.full(d, float(options["prior_precision"]))
        own = np.full(d, float(options["interaction_precision"]))
        own[0] = float(options["prior_precision"])
        self.prior = np.vstack([shared] + [own] * k)  # (K + 1, d) precisions
        self.mean = np.zeros((size, k + 1, d))
        if self.full:
            self.cov = np.tile(np.diag(1.0 / self.prior.ravel()), (size, 1, 1))
        else:
            self.cov = np.tile(1.0 / self.prior, (size, 1, 1))

    def _rows(self, x: FloatArray) -> FloatArray:
        """Shape (R, K, P): every arm's full design row."""
        size, d = x.shape
        z = np.zeros((size, self.k, (self.k + 1) * d))
        z[:, :, :d] = x[:, None, :]
        for a in range(self.k):
            z[:, a, (a + 1) * d : (a + 2) * d] = x
        return z

    def choose(self, x: FloatArray, strata: IntArray) -> IntArray:
        if self.full:
            z = self._rows(x)
            means = np.einsum("rkp,rp->rk", z, self.mean.reshape(x.shape[0], -1))
            scatter = np.einsum("rkp,rpq,rjq->rkj", z, self.cov, z, optimize=True)
            scatter += 1e-12 * np.eye(self.k)
            factor = np.linalg.cholesky(scatter)
            noise = np.einsum("rkj,rj->rk", factor, self.rng.standard_normal((x.shape[0], self.k)))
            draws = means + self.exploration * noise
        else:
            means = np.einsum("rkd,rd->rk", self.mean[:, 1:], x)
            variances = np.einsum("rkd,rd->rk", self.cov[:, 1:], x * x)
            noise = self.rng.standard_normal(means.shape)
            draws = means + self.exploration * np.sqrt(np.maximum(variances, 1e-300)) * noise
        return np.asarray(draws.argmax(axis=1), dtype=np.intp)

    def learn(
        self, rows: IntArray, arms: IntArray, x: FloatArray, strata: IntArray, y: FloatArray
    ) -> None:
        lam, d = self.forgetting, self.d
        if self.full:
            cov: Any = self.cov[rows]
            mean: Any = self.mean[rows].reshape(rows.size, -1)
            if lam != 1.0:
                precision = np.linalg.inv(cov)
                information = lam * np.einsum("rij,rj->ri", precision, mean)
                precision = lam * precision + np.diag((1.0 - lam) * self.prior.ravel())
                cov = np.linalg.inv(precision)
                cov = 0.5 * (cov + np.swapaxes(cov, 1, 2))
                mean = np.einsum("rij,rj->ri", cov, information)
            z = self._rows(x)[np.arange(rows.size), arms]
            sz = np.einsum("rij,rj->ri", cov, z)
            mu = np.einsum("rp,rp->r", mean, z)
            v = np.einsum("rp,rp->r", sz, z)
            s = _map_logit(mu, v, y)
            p = _expit(s)
            c = p * (1.0 - p)
            self.mean[rows] = (mean + (y - p)[:, None] * sz).reshape(rows.size, self.k + 1, d)
            self.cov[rows] = cov - (c / (1.0 + c * v))[:, None, None] * (
                sz[:, :, None] * sz[:, None, :]
            )
            return
        if lam != 1.0:
            var = self.cov[rows]
            precision = lam / var + (1.0 - lam) * self.prior
            self.mean[rows] = (lam / var) * self.mean[rows] / precision
            self.cov[rows] = 1.0 / precision
        own_index = arms + 1
        shared = self.cov[rows, 0] * x
        own = self.cov[rows, own_index] * x
        mu = np.einsum("rd,rd->r", self.mean[rows, 0] + self.mean[rows, own_index], x)
        v = np.einsum("rd,rd->r", shared + own, x)
        s = _map_logit(mu, v, y)
        p = _expit(s)
        c = p * (1.0 - p)
        step = (y - p)[:, None]
        self.mean[rows, 0] += step * shared
        self.mean[rows, own_index] += step * own
        square = c[:, None] * x * x
        self.cov[rows, 0] = 1.0 / (1.0 / self.cov[rows, 0] + square)
        self.cov[rows, own_index] = 1.0 / (1.0 / self.cov[rows, own_index] + square)

    def greedy(self, design: FloatArray, strata: IntArray) -> IntArray:
        means = np.einsum("rkd,cd->rck", self.mean[:, 1:], design)
        return np.asarray(means.argmax(axis=2), dtype=np.intp)


def _map_logit(mu: FloatArray, v: FloatArray, y: FloatArray) -> FloatArray:
    """Safeguarded Newton for ``s = mu + (y - expit(s)) v``, every row at once."""
    lo, hi = mu - v, mu + v
    s = mu.copy()
    for _ in range(_NEWTON_STEPS):
        p = _expit(s)
        g = s - mu - (y - p) * v
        hi = np.where(g > 0, s, hi)
        lo = np.where(g > 0, lo, s)
        nxt = s - g / (1.0 + p * (1.0 - p) * v)
        outside = (nxt < lo) | (nxt > hi)
        s = np.where(outside, 0.5 * (lo + hi), nxt)
    return s


class _Stratified:
    def __init__(
        self, size: int, k: int, strata: int, rng: np.random.Generator, options: dict[str, Any]
    ):
        self.rng = rng
        self.wins = np.zeros((size, strata, k))
        self.losses = np.zeros((size, strata, k))
        self.total_wins = np.zeros((size, k))
        self.total_losses = np.zeros((size, k))
        self.a0, self.b0 = options["prior"]
        self.pooled = options["pooling"] == "partial"
        self.strength = float(options["strength"])
        self.rows = np.arange(size, dtype=np.intp)

    def _parameters(
        self, wins: FloatArray, losses: FloatArray, total_wins: FloatArray, total_losses: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        if not self.pooled:
            return self.a0 + wins, self.b0 + losses
        alpha = self.a0 + np.maximum(total_wins - wins, 0.0)
        beta = self.b0 + np.maximum(total_losses - losses, 0.0)
        weight = alpha + beta
        keep = np.minimum(self.strength, weight) / weight
        return keep * alpha + wins, keep * beta + losses

    def choose(self, x: FloatArray, strata: IntArray) -> IntArray:
        rows = self.rows
        alpha, beta = self._parameters(
            self.wins[rows, strata], self.losses[rows, strata], self.total_wins, self.total_losses
        )
        return np.asarray(self.rng.beta(alpha, beta).argmax(axis=1), dtype=np.intp)

    def learn(
        self, rows: IntArray, arms: IntArray, x: FloatArray, strata: IntArray, y: FloatArray
    ) -> None:
        self.wins[rows, strata, arms] += y
        self.losses[rows, strata, arms] += 1.0 - y
        self.total_wins[rows, arms] += y
        self.total_losses[rows, arms] += 1.0 - y

    def greedy(self, design: FloatArray, strata: IntArray) -> IntArray:
        wins, losses = self.wins[:, strata], self.losses[:, strata]  # (R, C, K)
        alpha, beta = self._parameters(
            wins, losses, self.total_wins[:, None, :], self.total_losses[:, None, :]
        )
        return np.asarray((alpha / (alpha + beta)).argmax(axis=2), dtype=np.intp)


class _LinUCB:
    def __init__(
        self, size: int, k: int, d: int, rng: np.random.Generator, options: dict[str, Any]
    ):
        self.rng = rng
        self.alpha = float(options["alpha"])
        ridge = float(options["ridge"])
        self.inverse = np.tile(np.eye(d) / ridge, (size, k, 1, 1))
        self.b = np.zeros((size, k, d))
        self.theta = np.zeros((size, k, d))

    def choose(self, x: FloatArray, strata: IntArray) -> IntArray:
        width = np.maximum(np.einsum("rkij,ri,rj->rk", self.inverse, x, x, optimize=False), 0.0)
        values = np.einsum("rkd,rd->rk", self.theta, x) + self.alpha * np.sqrt(width)
        top = values.max(axis=1, keepdims=True)
        slack = 1e-12 * np.maximum(1.0, np.abs(top))
        keys = np.where(values >= top - slack, self.rng.random(values.shape), -1.0)
        return np.asarray(keys.argmax(axis=1), dtype=np.intp)

    def learn(
        self, rows: IntArray, arms: IntArray, x: FloatArray, strata: IntArray, y: FloatArray
    ) -> None:
        inverse = self.inverse[rows, arms]
        ax = np.einsum("rij,rj->ri", inverse, x)
        inverse = (
            inverse
            - (ax[:, :, None] * ax[:, None, :])
            / (1.0 + np.einsum("ri,ri->r", ax, x))[:, None, None]
        )
        b = self.b[rows, arms] + y[:, None] * x
        self.inverse[rows, arms] = inverse
        self.b[rows, arms] = b
        self.theta[rows, arms] = np.einsum("rij,rj->ri", inverse, b)

    def greedy(self, design: FloatArray, strata: IntArray) -> IntArray:
        values = np.einsum("rkd,cd->rck", self.theta, design)
        return np.asarray(values.argmax(axis=2), dtype=np.intp)


# -- a chunk of replications ---------------------------------------------------


@attrs.frozen
class _Job:
    policy: str
    environment: Environment
    cold_start: int
    total_rounds: int
    delay: int
    missing: float
    options: dict[str, Any]
    table: _Table
    strata: int


@attrs.frozen(eq=False)
class _Chunk:
    chosen: npt.NDArray[np.int16]
    rewards: npt.NDArray[np.int8]
    observed: npt.NDArray[np.bool_]
    regret: FloatArray
    optimal: npt.NDArray[np.bool_]
    learnt: npt.NDArray[np.int16]
    seconds: float
    worker: int


def _state(job: _Job, size: int, k: int, rng: np.random.Generator) -> Any:
    d = job.table.design.shape[1]
    if job.policy == "logistic-thompson":
        return _Logistic(size, k, d, rng, job.options)
    if job.policy == "stratified-thompson":
        return _Stratified(size, k, job.strata, rng, job.options)
    return _LinUCB(size, k, d, rng, job.options)


def _cold_order(rng: np.random.Generator, size: int, k: int, pulls: int) -> IntArray:
    base = np.tile(np.repeat(np.arange(k, dtype=np.intp), pulls), (size, 1))
    return np.asarray(rng.permuted(base, axis=1), dtype=np.intp)


def _run_chunk(
    job: _Job, size: int, seed: np.random.SeedSequence, progress: Progress | None = None
) -> _Chunk:
    env, table = job.environment, job.table
    k, total, cold = len(env.arms), job.total_rounds, job.cold_start * len(env.arms)
    rng = np.random.default_rng(seed)
    order = _cold_order(rng, size, k, job.cold_start).T.copy() if cold else None
    contexts = env.draw_contexts(rng, size, total)
    # The context of every visitor as a row of the table (mixed radix over the features).
    combo = np.zeros((size, total), dtype=np.intp)
    for feature, n in zip(table.features, table.radix, strict=True):
        combo = combo * n + contexts[feature]
    combo = np.ascontiguousarray(combo.T)
    uniforms = rng.random((total, size))
    observed = (
        rng.random((total, size)) >= job.missing
        if job.missing > 0
        else np.ones((total, size), dtype=np.bool_)
    )
    state = _state(job, size, k, rng)
    chosen = np.empty((total, size), dtype=np.intp)
    rewards = np.empty((total, size), dtype=np.float64)
    regret = np.empty((total, size))
    optimal = np.empty((total, size), dtype=np.bool_)
    rows = np.arange(size, dtype=np.intp)
    delay, partial = job.delay, job.missing > 0
    start = time.perf_counter()
    for t in range(total):
        here = combo[t]
        if order is not None and t < cold:
            arms = order[t]
        else:
            arms = state.choose(table.design[here], table.strata[here])
        p = env.probabilities(t, {f: levels[:, t] for f, levels in contexts.items()})
        if p.ndim == 1:
            p = np.broadcast_to(p, (size, k))
        best, p_chosen = p.max(axis=1), p[rows, arms]
        chosen[t] = arms
        np.less(uniforms[t], p_chosen, out=rewards[t], casting="unsafe")
        np.subtract(best, p_chosen, out=regret[t])
        optimal[t] = p_chosen >= best - 1e-12
        s = t - delay
        if s >= 0:
            then = combo[s]
            if partial:
                seen = observed[s]
                then = then[seen]
                state.learn(
                    rows[seen],
                    chosen[s][seen],
                    table.design[then],
                    table.strata[then],
                    rewards[s][seen],
                )
            else:
                state.learn(rows, chosen[s], table.design[then], table.strata[then], rewards[s])
        if progress is not None and t % _PROGRESS_EVERY == 0:
            progress(t / total)
    seconds = time.perf_counter() - start
    learnt = state.greedy(table.design, table.strata)
    return _Chunk(
        chosen.T.astype(np.int16),
        rewards.T.astype(np.int8),
        np.ascontiguousarray(observed.T),
        np.ascontiguousarray(regret.T),
        np.ascontiguousarray(optimal.T),
        learnt.astype(np.int16),
        seconds,
        os.getpid(),
    )


# -- the entry point (called by simulate) ----------------------------------------


def _options(
    policy: str, arms: tuple[Arm, ...], spec: ContextSpec, options: Mapping[str, Any]
) -> tuple[dict[str, Any], tuple[str, ...] | None, int]:
    """Check the options by building the real policy; what the vectorised state needs."""
    try:
        if policy == "logistic-thompson":
            lt = LogisticThompson(arms, spec, seed=0, **options)
            config = lt.config()
            return config, None, 0
        if policy == "stratified-thompson":
            st = StratifiedThompson(arms, spec=spec, seed=0, **options)
            return st.config(), st.by, st.strata
        lu = LinUCB(arms, spec, seed=0, **options)
        return lu.config(), None, 0
    except TypeError as exc:
        raise InvalidArgumentError(f"bad option for policy {policy!r}: {exc}") from exc


def simulate_contextual(
    policy: str,
    environment: Environment,
    *,
    rounds: int,
    cold_start: int,
    replications: int,
    seed: np.random.SeedSequence,
    delay: int,
    missing: float,
    workers: int,
    chunk_size: int,
    progress: Progress | None,
    options: Mapping[str, Any],
) -> ContextualSimulationResult:
    """Run a contextual policy vectorised (``simulate`` has checked all but the options)."""
    arms = tuple(environment.arms)
    given = dict(options)
    spec = given.pop("spec", None)
    if spec is None:
        spec = spec_from_environment(environment)
    elif not isinstance(spec, ContextSpec):
        raise InvalidArgumentError(f"spec must be a ContextSpec, got {spec!r}")
    config, by, strata = _options(policy, arms, spec, given)
    if by is not None and not all(isinstance(spec.variable(b), Categorical) for b in by):
        raise InvalidArgumentError("strata need categorical variables")
    table = _table(environment, spec, by)
    total = len(arms) * cold_start + rounds
    sizes = [chunk_size] * (replications // chunk_size)
    if replications % chunk_size:
        sizes.append(replications % chunk_size)
    seeds = seed.spawn(len(sizes))
    job = _Job(policy, environment, cold_start, total, delay, float(missing), config, table, strata)
    chunks = run_chunks(_run_chunk, job, sizes, seeds, workers, progress)
    busy: dict[int, float] = {}
    for chunk in chunks:
        busy[chunk.worker] = busy.get(chunk.worker, 0.0) + chunk.seconds
    probabilities = _table_probabilities(environment, table)
    return ContextualSimulationResult(
        arms=arms,
        policy=policy,
        environment=repr(environment),
        options={key: _plain(value) for key, value in options.items()},
        rounds=rounds,
        pulls_per_arm=cold_start,
        delay=delay,
        missing=float(missing),
        seed=seed.entropy if not seed.spawn_key else None,
        chunk_size=chunk_size,
        workers=workers,
        chosen=np.concatenate([c.chosen for c in chunks]),
        rewards=np.concatenate([c.rewards for c in chunks]),
        observed=np.concatenate([c.observed for c in chunks]),
        regret=np.concatenate([c.regret for c in chunks]),
        alpha=None,
        beta=None,
        mean_rates=environment.mean_rates(total),
        seconds=max(busy.values()),
        optimal=np.concatenate([c.optimal for c in chunks]),
        contexts=table.labels,
        context_shares=table.shares,
        context_best=np.asarray(probabilities.argmax(axis=1), dtype=np.intp),
        learnt=np.concatenate([c.learnt for c in chunks]),
    )


def _table_probabilities(environment: Environment, table: _Table) -> FloatArray:
    """Shape (C, K): every context's success probabilities (at round 0)."""
    count = len(table.labels)
    indices = np.array(
        list(itertools.product(*(range(n) for n in table.radix))), dtype=np.intp
    ).reshape(count, len(table.features))
    p = environment.probabilities(0, {f: indices[:, j] for j, f in enumerate(table.features)})
    return np.asarray(np.broadcast_to(p, (count, len(environment.arms))), dtype=np.float64)


def _plain(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return repr(value)
