"""The simulation runner: many replications of a study, vectorized or one decision at a time.

The policy kinds ``"thompson"``, ``"ucb1"``, ``"klucb"`` and ``"uniform"`` run
vectorized: every replication of a chunk advances one round at a time with
array operations (:data:`POLICY_NAMES`; the contextual runner vectorizes
:data:`~speechbandit.sim.CONTEXTUAL_POLICY_NAMES`). Any other registered kind
(:func:`~speechbandit.policy_kinds`: your own too) and a factory ``(arms, seed)
-> Policy`` run through the public ``select``/``update`` API, one decision at a
time.
Visitors can be split between several robots that share one posterior or
keep their own (``robots=``, ``shared=``).

Replications are split into chunks of ``chunk_size``; chunk ``i`` draws all
its randomness from ``SeedSequence(seed).spawn(n)[i]``, so a seed gives the
same result whatever the number of ``workers`` (processes) running the chunks.
"""

from __future__ import annotations

import inspect
import math
import numbers
import os
import pickle
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt

from ..arms import Arm
from ..checks import check_flag, number
from ..errors import InvalidArgumentError
from ..policies import KLUCB, ColdStart, ThompsonSampling, policy_kinds
from ..policies._registry import find_kind, policy_tags
from ..policies.klucb import klucb_index
from ..policies.ucb1 import ucb1_index
from ..propensity import MIN_PARAMETER
from ..protocols import PersistentPolicy, Policy
from ._chunks import run_chunks
from .contextual import CONTEXTUAL_POLICY_NAMES
from .environments import Contexts, Environment
from .results import SimulationResult

__all__ = [
    "MAX_CHUNK_BYTES",
    "MAX_DECISIONS",
    "POLICY_NAMES",
    "PolicyFactory",
    "runnable_kinds",
    "simulate",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
#: ``factory(arms, seed) -> Policy``: how the simulator builds a policy of its own.
PolicyFactory = Callable[[Sequence[Arm], int], Policy]
Progress = Callable[[float], None]

_PROGRESS_EVERY: Final = 16
#: Runs up to this long keep every parameter of a plain run small enough for Generator.beta.
_PLAIN_ROUNDS: Final = 10**6
#: The most decisions (replications x decisions per replication) one call simulates.
MAX_DECISIONS: Final = 10**10
#: The most memory one chunk of replications may take: a chunk keeps about
#: :data:`_BYTES_PER_DECISION` bytes per decision of each of its replications.
MAX_CHUNK_BYTES: Final = 2 * 1024**3
_BYTES_PER_DECISION: Final = 64


@attrs.frozen
class _Job:
    """Everything a chunk needs (picklable, sent to worker processes)."""

    policy: str | PolicyFactory
    environment: Environment
    pulls_per_arm: int
    total_rounds: int
    delay: int
    missing: float
    options: dict[str, Any]
    robots: int = 1
    shared: bool = True
    cold_start_per_robot: bool = False


@attrs.frozen(eq=False)
class _Chunk:
    chosen: npt.NDArray[np.int16]
    rewards: npt.NDArray[np.int8]
    observed: npt.NDArray[np.bool_]
    regret: FloatArray
    alpha: FloatArray | None
    beta: FloatArray | None
    seconds: float
    worker: int


# -- the vectorized policies ---------------------------------------------------
#
# Each keeps one row of state per (replication, robot): rows ``j * size`` to
# ``(j + 1) * size`` belong to robot ``j`` (one block when the robots share a
# posterior). ``choose(lo, hi, out)`` writes the arm of each row in ``lo:hi``
# to ``out``; ``learn(rows, arms, rewards)`` takes global row indices.


def _logit_keys(rng: np.random.Generator, alpha: FloatArray, beta: FloatArray) -> FloatArray:
    """``log X - log Y``, ``X ~ Gamma(alpha)``, ``Y ~ Gamma(beta)``: Beta draws in logit space.

    A shape below 1 is drawn as ``G(a) = G(a + 1) * U ** (1 / a)``, in logarithms:
    ``log G(a + 1) + log(U) / a``, so a tiny shape gives a very negative logarithm
    rather than a gamma variate of exactly 0. The boosted gamma variates are all far
    from 0, so the bulk is one ratio and one logarithm; the ``log(U) / a`` terms are
    added where a shape is below 1 only.
    """
    small_a, small_b = alpha < 1.0, beta < 1.0
    some_a, some_b = bool(small_a.any()), bool(small_b.any())
    keys = rng.standard_gamma(np.where(small_a, alpha + 1.0, alpha) if some_a else alpha)
    keys /= rng.standard_gamma(np.where(small_b, beta + 1.0, beta) if some_b else beta)
    np.log(keys, out=keys)
    flat = keys.reshape(-1)
    for some, small, shape, sign in ((some_a, small_a, alpha, 1.0), (some_b, small_b, beta, -1.0)):
        if some:
            where = np.flatnonzero(small)
            # 1 - U lies in (0, 1]: its logarithm is finite.
            flat[where] += sign * np.log1p(-rng.random(where.size)) / shape.reshape(-1)[where]
    if some_a and some_b:
        # Both terms -inf (two shapes below ~1e-306): no information, a coin flip.
        np.nan_to_num(keys, copy=False, nan=0.0, posinf=np.inf, neginf=-np.inf)
    return keys


def _argmax_ties_at_random(rng: np.random.Generator, keys: FloatArray, out: IntArray) -> IntArray:
    """Per row the index of the largest key; among exactly equal largest keys one at random."""
    keys.argmax(axis=1, out=out)
    tied = keys == np.take_along_axis(keys, out[:, None], axis=1)
    if np.count_nonzero(tied) > out.size:  # some row has more than its one leader
        several = np.count_nonzero(tied, axis=1) > 1
        lots = np.where(tied[several], rng.random((int(several.sum()), keys.shape[1])), -1.0)
        out[several] = lots.argmax(axis=1)
    return out


class _Thompson:
    """Beta-Bernoulli Thompson sampling on (rows, K) arrays.

    The draw compares the arms on the logit scale: ``log X - log Y`` for
    ``X ~ Gamma(alpha)`` and ``Y ~ Gamma(beta)`` is ``logit(X / (X + Y))``, a
    ``Beta(alpha, beta)`` draw on a scale where draws next to 1 (or 0) stay
    distinct: under forgetting a parameter below about 0.05 makes a float64
    Beta draw exactly 1.0, and the first of several such arms would always win.
    Exactly equal keys (two infinite ones, say) are broken uniformly at random.

    When no parameter can ever fall below 1 (priors >= 1, no forgetting, a
    bounded run) the draw is numpy's ``Generator.beta`` itself: a Beta draw
    with both parameters >= 1 is 1.0 or 0.0 with probability below 1e-10, and
    two continuous draws are equal with probability about 2**-52 per pair, so
    this path does not look for ties.
    """

    def __init__(
        self, rows: int, k: int, rng: np.random.Generator, options: dict[str, Any], total: int
    ):
        self.rng = rng
        self.k = k
        self.alpha0 = np.asarray(options["alpha0"], dtype=np.float64)
        self.beta0 = np.asarray(options["beta0"], dtype=np.float64)
        self.alpha = np.tile(self.alpha0, (rows, 1))
        self.beta = np.tile(self.beta0, (rows, 1))
        # Flat views: one scatter-add per parameter is the cheapest update of one arm per row.
        self.flat_alpha = self.alpha.reshape(-1)
        self.flat_beta = self.beta.reshape(-1)
        self.forgetting = float(options["forgetting"])
        self.discount_all = options["discount"] == "all"
        self._rows: IntArray | None = None
        self._base = np.empty(0, dtype=np.intp)
        self._failures = np.empty(rows)
        self.plain = (
            self.forgetting == 1.0
            and float(min(self.alpha0.min(), self.beta0.min())) >= 1.0
            and total <= _PLAIN_ROUNDS
        )

    def choose(self, lo: int, hi: int, out: IntArray) -> IntArray:
        alpha, beta = self.alpha[lo:hi], self.beta[lo:hi]
        if self.plain:
            return self.rng.beta(alpha, beta).argmax(axis=1, out=out)
        return _argmax_ties_at_random(self.rng, _logit_keys(self.rng, alpha, beta), out)

    def learn(self, rows: IntArray, arms: IntArray, rewards: FloatArray) -> None:
        lam = self.forgetting
        alpha, beta = self.alpha, self.beta
        if lam == 1.0 or self.discount_all:
            if self.discount_all and lam != 1.0:
                for params, prior in ((alpha, self.alpha0), (beta, self.beta0)):
                    part = params[rows]
                    part -= prior
                    part *= lam
                    part += prior
                    params[rows] = part
            if rows is not self._rows:  # the same block of rows round after round: cache it
                self._rows, self._base = rows, rows * self.k
            flat = self._base + arms
            np.add.at(self.flat_alpha, flat, rewards)
            np.add.at(
                self.flat_beta, flat, np.subtract(1.0, rewards, out=self._failures[: rows.size])
            )
        else:
            # The floor ThompsonSampling keeps, so a run follows the one-at-a-time policy
            # and its exact propensities exactly.
            alpha[rows, arms] = np.maximum(lam * alpha[rows, arms] + rewards, MIN_PARAMETER)
            beta[rows, arms] = np.maximum(lam * beta[rows, arms] + (1.0 - rewards), MIN_PARAMETER)


class _Index:
    def __init__(
        self, rows: int, k: int, rng: np.random.Generator, options: dict[str, Any], total: int
    ):
        self.rng = rng
        self.counts = np.zeros((rows, k))
        self.sums = np.zeros((rows, k))
        c = float(options.get("c", 0.0))
        kind = options["kind"]
        self.index: Callable[[FloatArray, FloatArray, FloatArray], FloatArray] = (
            ucb1_index if kind == "ucb1" else (lambda m, n, t: klucb_index(m, n, t, c))
        )

    def choose(self, lo: int, hi: int, out: IntArray) -> IntArray:
        counts = self.counts[lo:hi]
        untried = counts == 0.0
        safe = np.where(untried, 1.0, counts)
        total = counts.sum(axis=1, keepdims=True)
        values = self.index(self.sums[lo:hi] / safe, safe, total)
        values[untried] = np.inf
        top = values.max(axis=1, keepdims=True)
        # The core's tie rule: leaders within 1e-12 (relative) of the top, one at random.
        slack = np.where(np.isinf(top), 0.0, 1e-12 * np.maximum(1.0, np.abs(top)))
        keys = np.where(values >= top - slack, self.rng.random(values.shape), -1.0)
        return np.argmax(keys, axis=1, out=out)

    def learn(self, rows: IntArray, arms: IntArray, rewards: FloatArray) -> None:
        self.counts[rows, arms] += 1.0
        self.sums[rows, arms] += rewards


class _Uniform:
    def __init__(
        self, rows: int, k: int, rng: np.random.Generator, options: dict[str, Any], total: int
    ):
        self.rng, self.k = rng, k

    def choose(self, lo: int, hi: int, out: IntArray) -> IntArray:
        out[:] = self.rng.integers(self.k, size=hi - lo)
        return out

    def learn(self, rows: IntArray, arms: IntArray, rewards: FloatArray) -> None:
        pass


_VECTORIZED: Final[dict[str, Any]] = {
    "thompson": _Thompson,
    "ucb1": _Index,
    "klucb": _Index,
    "uniform": _Uniform,
}

#: The policy kinds the runner vectorizes (the others run one decision at a time).
POLICY_NAMES: Final = tuple(_VECTORIZED)


@attrs.frozen
class _KindFactory:
    """``(arms, seed) -> cls(arms, seed=seed, **options)``: a registered kind the runner
    does not vectorize, run one decision at a time (picklable for the workers)."""

    cls: type
    options: dict[str, Any]

    def __call__(self, arms: Sequence[Arm], seed: int) -> Policy:
        policy: Policy = self.cls(arms, seed=seed, **self.options)
        return policy


def runnable_kinds() -> tuple[str, ...]:
    """Every registered kind :func:`simulate` runs: all but the wrappers (cold start, fleet),
    which need a policy to wrap (the simulator gives every run its cold start)."""
    return tuple(kind for kind, cls in policy_kinds().items() if not policy_tags(cls).wraps)


def _kind_factory(kind: str, environment: Environment, options: Mapping[str, Any]) -> _KindFactory:
    """The factory of a registered kind the runner does not vectorize, options checked."""
    cls = find_kind(kind)
    if cls is None or policy_tags(cls).wraps:
        named = ", ".join(repr(name) for name in runnable_kinds())
        why = (
            f"{kind!r} wraps another policy (the simulator gives every run its cold start)"
            if cls is not None
            else f"got {kind!r}"
        )
        raise InvalidArgumentError(
            f"'policy' must be one of {named} (or a factory (arms, seed) -> Policy); {why}"
        )
    given = dict(options)
    if policy_tags(cls).contextual and "spec" not in given:
        from .contextual import spec_from_environment

        given["spec"] = spec_from_environment(environment)
    try:
        cls(environment.arms, seed=0, **given)
    except TypeError as exc:
        raise InvalidArgumentError(f"bad option for policy {kind!r}: {exc}") from exc
    return _KindFactory(cls, given)


def _cold_order(rng: np.random.Generator, size: int, k: int, pulls: int) -> IntArray:
    """Per replication a uniformly random order of the K x pulls cold-start pulls.

    ColdStart draws each pull weighted by the pulls each arm has left, which
    makes every order of the multiset equally likely: this is that distribution.
    """
    base = np.tile(np.repeat(np.arange(k, dtype=np.intp), pulls), (size, 1))
    return np.asarray(rng.permuted(base, axis=1), dtype=np.intp)


def _at(contexts: Contexts, t: int) -> dict[str, IntArray]:
    return {feature: levels[:, t] for feature, levels in contexts.items()}


def _vectorized_chunk(
    job: _Job, size: int, seed: np.random.SeedSequence, progress: Progress | None
) -> _Chunk:
    env = job.environment
    k, total, cold = len(env.arms), job.total_rounds, job.pulls_per_arm * len(env.arms)
    # Separate robots: robot t % n serves visitor t; its own m-th visitor is t // n.
    n = 1 if job.shared else job.robots
    # A cold start per robot (each robot pulls every arm itself on its own first
    # visitors), around one shared posterior or separate ones.
    c = job.robots if job.cold_start_per_robot or not job.shared else 1
    rng = np.random.default_rng(seed)
    orders = (
        [_cold_order(rng, size, k, job.pulls_per_arm).T.copy() for _ in range(c)] if cold else []
    )
    contexts = env.draw_contexts(rng, size, total)
    # Round-major (T, R) arrays: each round reads and writes contiguous rows, and the
    # rows' views are made once (they are the loop's only Python-level overhead).
    uniforms = rng.random((total, size))
    partial = job.missing > 0
    observed = rng.random((total, size)) >= job.missing if partial else None
    assert isinstance(job.policy, str)
    state = _VECTORIZED[job.policy](size * n, k, rng, job.options, total)
    chosen = np.empty((total, size), dtype=np.intp)
    rewards = np.empty((total, size), dtype=np.float64)
    p_chosen = np.empty((total, size), dtype=np.float64)
    best = np.empty(total, dtype=np.float64)
    regret: FloatArray | None = None
    chosen_t, rewards_t, p_t, uniforms_t = (
        list(chosen),
        list(rewards),
        list(p_chosen),
        list(uniforms),
    )
    rows = np.arange(size, dtype=np.intp)
    blocks = [rows + j * size for j in range(n)]
    last_p: FloatArray | None = None
    top = 0.0
    delay = job.delay
    no_context: dict[str, IntArray] = {}
    start = time.perf_counter()
    for t in range(total):
        j = t % n if n > 1 else 0
        i, m = (t % c, t // c) if c > 1 else (0, t)
        arms = chosen_t[t]
        if m < cold:
            arms[:] = orders[i][m]
        else:
            state.choose(j * size, (j + 1) * size, arms)
        p = env.probabilities(t, _at(contexts, t) if contexts else no_context)
        if p.ndim == 1:
            if p is not last_p:
                last_p, top = p, float(p.max())
            best[t] = top
            p.take(arms, out=p_t[t], mode="clip")  # 'raise' would buffer; arms are valid
        else:
            if regret is None:
                regret = np.full((total, size), np.nan)
            p_t[t][:] = p[rows, arms]
            np.subtract(p.max(axis=1), p_t[t], out=regret[t])
        # reward = [u < p]: p - u > 0 exactly when u < p, so its ceiling is 1.0, else 0.0 or
        # -0.0 (two float operations; a bool result cast to float costs ten times more).
        np.subtract(p_t[t], uniforms_t[t], out=rewards_t[t])
        np.ceil(rewards_t[t], out=rewards_t[t])
        s = t - delay
        if s >= 0:
            owner = blocks[s % n if n > 1 else 0]
            if observed is not None:
                seen = observed[s]
                state.learn(owner[seen], chosen_t[s][seen], rewards_t[s][seen])
            else:
                state.learn(owner, chosen_t[s], rewards_t[s])
        if progress is not None and t % _PROGRESS_EVERY == 0:
            progress(t / total)
    seconds = time.perf_counter() - start
    # Regret in one pass, written straight into the result's (R, T) layout.
    by_replication = np.empty((size, total))
    if regret is None:
        np.subtract(best, p_chosen.T, out=by_replication)
    else:
        shared_rows = np.isnan(regret)  # rounds with one probability row for all replications
        if shared_rows.any():
            regret[shared_rows] = (best[:, None] - p_chosen)[shared_rows]
        by_replication[:] = regret.T
    alpha = getattr(state, "alpha", None) if n == 1 else None
    beta = getattr(state, "beta", None) if n == 1 else None
    return _Chunk(
        chosen.T.astype(np.int16),
        rewards.T.astype(np.int8),
        np.ones((size, total), dtype=np.bool_) if observed is None else observed.T.copy(),
        by_replication,
        alpha,
        beta,
        seconds,
        os.getpid(),
    )


# -- the one-decision-at-a-time path -------------------------------------------


def _make_policy(factory: PolicyFactory, arms: tuple[Arm, ...], seed: int) -> Policy:
    policy = factory(arms, seed)
    if not isinstance(policy, Policy):
        raise InvalidArgumentError(
            f"the policy factory must return a Policy (select, update, propensities, arms), "
            f"got {policy!r}"
        )
    if [a.name for a in policy.arms] != [a.name for a in arms]:
        raise InvalidArgumentError(
            "the factory's policy must have the environment's arms in its order "
            f"{[a.name for a in arms]}, got {[a.name for a in policy.arms]}"
        )
    return policy


def _factory_chunk(
    job: _Job, size: int, seed: np.random.SeedSequence, progress: Progress | None
) -> _Chunk:
    env = job.environment
    arms = env.arms
    k, total, cold = len(arms), job.total_rounds, job.pulls_per_arm * len(arms)
    n = 1 if job.shared else job.robots
    position = {arm.name: i for i, arm in enumerate(arms)}
    chosen = np.empty((size, total), dtype=np.int16)
    rewards = np.empty((size, total), dtype=np.int8)
    observed = np.ones((size, total), dtype=np.bool_)
    regret = np.empty((size, total))
    alpha = np.full((size, k), np.nan)
    beta = np.full((size, k), np.nan)
    factory = job.policy
    assert callable(factory)
    start = time.perf_counter()
    for j, replication in enumerate(seed.spawn(size)):
        env_seed, policy_seed, cold_seed = replication.spawn(3)
        rng = np.random.default_rng(env_seed)
        pairs = (
            [(policy_seed, cold_seed)]
            if n == 1
            else list(zip(policy_seed.spawn(n), cold_seed.spawn(n), strict=True))
        )
        policies: list[Policy] = []
        orders: list[IntArray | None] = []
        for robot_seed, robot_cold_seed in pairs:
            policy = _make_policy(factory, arms, int(robot_seed.generate_state(1)[0]))
            order: IntArray | None = None
            if cold and isinstance(policy, PersistentPolicy):
                policy = ColdStart(policy, pulls_per_arm=job.pulls_per_arm, seed=robot_cold_seed)
            elif cold:
                cold_rng = np.random.default_rng(robot_cold_seed)
                order = _cold_order(cold_rng, 1, k, job.pulls_per_arm)[0]
            policies.append(policy)
            orders.append(order)
        contexts = env.draw_contexts(rng, 1, total)
        uniforms = rng.random(total).tolist()
        if job.missing > 0:
            observed[j] = rng.random(total) >= job.missing
        seen = observed[j].tolist()
        played: list[int] = []
        won: list[int] = []
        asked: list[dict[str, Any] | None] = []
        # The decision's context goes back with its reward (policies written before
        # update(context=) existed are still called without it).
        takes_context = _takes_context(policies[0])
        for t in range(total):
            robot, m = (t % n, t // n) if n > 1 else (0, t)
            policy, order = policies[robot], orders[robot]
            context = env.context_at(contexts, 0, t) or None
            asked.append(context)
            if order is not None and m < cold:
                i = int(order[m])
            else:
                arm = policy.select(context)
                name = getattr(arm, "name", None)
                i = position.get(name, -1) if isinstance(name, str) else -1
                if i < 0 or arms[i] != arm:
                    raise InvalidArgumentError(f"the policy chose {arm!r}, not one of its arms")
            p = env.probabilities(t, _at(contexts, t) if contexts else {})
            row = p if p.ndim == 1 else p[0]
            reward = 1 if uniforms[t] < row[i] else 0
            played.append(i)
            won.append(reward)
            regret[j, t] = float(row.max() - row[i])
            s = t - job.delay
            if s >= 0 and seen[s]:
                learner = policies[s % n]
                if takes_context:
                    learner.update(arms[played[s]], float(won[s]), context=asked[s])
                else:
                    learner.update(arms[played[s]], float(won[s]))
        chosen[j] = played
        rewards[j] = won
        if n == 1:
            _final_posteriors(policies[0], arms, alpha[j], beta[j])
        if progress is not None:
            progress((j + 1) / size)
    seconds = time.perf_counter() - start
    has_posteriors = not np.isnan(alpha).any()
    return _Chunk(
        chosen,
        rewards,
        observed,
        regret,
        alpha if has_posteriors else None,
        beta if has_posteriors else None,
        seconds,
        os.getpid(),
    )


def _takes_context(policy: Policy) -> bool:
    try:
        parameters = inspect.signature(policy.update).parameters
    except (TypeError, ValueError):
        return True
    return "context" in parameters or any(
        p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values()
    )


def _final_posteriors(
    policy: Policy, arms: tuple[Arm, ...], alpha: FloatArray, beta: FloatArray
) -> None:
    """Fill ``alpha`` and ``beta`` from a policy's Beta posteriors, if it keeps them."""
    posteriors = getattr(policy, "posteriors", None)
    if not callable(posteriors):
        return
    try:
        beliefs = posteriors()
    except (InvalidArgumentError, AttributeError, NotImplementedError):
        return
    for i, arm in enumerate(arms):
        belief = beliefs.get(arm.name) if isinstance(beliefs, Mapping) else None
        if belief is None or not hasattr(belief, "alpha"):
            return
        alpha[i], beta[i] = belief.alpha, belief.beta


def _run_chunk(
    job: _Job, size: int, seed: np.random.SeedSequence, progress: Progress | None = None
) -> _Chunk:
    if isinstance(job.policy, str):
        return _vectorized_chunk(job, size, seed, progress)
    return _factory_chunk(job, size, seed, progress)


# -- checking the call ---------------------------------------------------------

_COUNT: Final = number(integer=True, low=0)
_POSITIVE: Final = number(integer=True, low=1)
_MISSING: Final = number(low=0.0, high=1.0, high_open=True)
_SEED: Final = number(integer=True, low=0, high=2**128)

_OPTIONS: Final[dict[str, frozenset[str]]] = {
    "thompson": frozenset({"prior", "forgetting", "discount"}),
    "ucb1": frozenset(),
    "klucb": frozenset({"c"}),
    "uniform": frozenset(),
}


def _options(policy: str, arms: tuple[Arm, ...], options: Mapping[str, Any]) -> dict[str, Any]:
    allowed = _OPTIONS[policy]
    unknown = sorted(set(options) - allowed)
    if unknown:
        known = ", ".join(sorted(allowed)) or "none"
        raise InvalidArgumentError(
            f"unknown option(s) {', '.join(unknown)} for policy {policy!r}; it takes: {known}"
        )
    if policy == "thompson":
        # The core policy checks the options; the vectorized run copies its priors.
        model = ThompsonSampling(arms, seed=0, **options)
        return {
            "alpha0": [model.prior(a).alpha for a in arms],
            "beta0": [model.prior(a).beta for a in arms],
            "forgetting": model.forgetting,
            "discount": options.get("discount", "played"),
        }
    if policy == "klucb":
        model_c = KLUCB(arms, seed=0, **options)
        return {"kind": "klucb", "c": model_c.config()["c"]}
    if policy == "ucb1":
        return {"kind": "ucb1"}
    return {}


def _seed_sequence(seed: object) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, np.random.Generator):
        return np.random.SeedSequence(int(seed.integers(0, 2**63)))
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise InvalidArgumentError(
            f"'seed' must be a whole number >= 0, a SeedSequence, a Generator or None, got {seed!r}"
        )
    return np.random.SeedSequence(int(_SEED("seed", seed)))


def _pulls(pulls_per_arm: object, cold_start: object) -> int:
    """``pulls_per_arm``, or the deprecated ``cold_start`` spelling of it (with a warning)."""
    pulls = int(_COUNT("pulls_per_arm", pulls_per_arm))
    if cold_start is None:
        return pulls
    old = int(_COUNT("cold_start", cold_start))
    if pulls not in (5, old):
        raise InvalidArgumentError(
            f"pulls_per_arm={pulls} and cold_start={old}: give pulls_per_arm only "
            "(cold_start is its deprecated spelling), not both"
        )
    warnings.warn(
        "simulate(cold_start=) is deprecated; use pulls_per_arm=",
        DeprecationWarning,
        stacklevel=3,
    )
    return old


def simulate(
    policy: str | PolicyFactory,
    environment: Environment,
    *,
    rounds: int = 450,
    pulls_per_arm: int = 5,
    replications: int = 1000,
    seed: int | np.random.SeedSequence | np.random.Generator | None = None,
    delay: int = 0,
    missing: float = 0.0,
    robots: int = 1,
    shared: bool = True,
    cold_start_per_robot: bool = False,
    workers: int = 1,
    chunk_size: int | None = None,
    progress: Progress | None = None,
    cold_start: int | None = None,
    **policy_options: Any,
) -> SimulationResult:
    """Run a study ``replications`` times and collect what happened.

    Every replication makes ``K * pulls_per_arm + rounds`` decisions, like the
    field study's 30 cold-start pulls and 450 rounds: first each arm
    ``pulls_per_arm`` times in a random order, then the policy's choices.
    Rewards are Bernoulli draws from the environment's probabilities; regret
    is the expected (pseudo-)regret against the best arm of each round and
    context.

    Parameters
    ----------
    policy : str or callable
        A registered policy kind (:func:`~speechbandit.policy_kinds`):
        ``"thompson"``, ``"ucb1"``, ``"klucb"`` and ``"uniform"`` run
        vectorized, as do the contextual ``"logistic-thompson"``,
        ``"stratified-thompson"`` and ``"linucb"``; any other kind runs its
        policy one decision at a time (its options are its ``__init__``'s).
        Or a factory ``(arms, seed) -> Policy``
        run one decision at a time through ``select`` and ``update`` (a
        persistent policy gets its cold start from :class:`~speechbandit.ColdStart`).
    environment : Environment
        Where rewards come from (:class:`BernoulliEnvironment`, ...).
    rounds : int
        Decisions after the cold start.
    pulls_per_arm : int
        Cold-start pulls per arm (5, as in the field study).
    replications : int
        Independent repetitions of the study.
    seed : int, SeedSequence, Generator or None
        The same seed and ``chunk_size`` give the same result, whatever ``workers``.
    delay : int
        The reward of a round reaches the policy ``delay`` rounds later (0: at once).
        Rewards due after the last round never arrive.
    missing : float in [0, 1)
        The probability that a visitor gives no reward at all: the policy
        learns nothing from that round (it still counts in cumulative reward).
    robots : int
        Robots the visitors are split between: visitor ``t`` meets robot
        ``t % robots``.
    shared : bool
        Whether the robots learn one policy together (every robot's reward
        reaches the one posterior at once, and the fleet does one cold start),
        or each keeps its own (its own cold start on its own first visitors,
        its own posterior). With ``shared=True`` the robot count changes
        nothing: a fleet with one posterior is one learner (as the real fleet,
        docs/fleet.md, which does one cold start for the fleet by default).
    cold_start_per_robot : bool
        With ``shared=True``: each robot still makes its own cold start on its
        own first visitors (``pulls_per_arm`` pulls of each arm per robot) while
        the posterior is shared, as a real fleet does with
        ``fleet_policy(..., cold_start="robot")``. Named policies only.
    workers : int
        Processes to run the chunks on (1: this process).
    chunk_size : int or None
        Replications per chunk, each chunk with its own random stream. By
        default ``min(1000, max(250, ceil(replications / 2)))``: chunks large
        enough for the array operations to dominate the per-round overhead,
        and at least two of them for 500 replications or more, so two
        workers share the work. It depends on ``replications`` only, never
        on ``workers``.
    progress : callable or None
        Called with the fraction done, in [0, 1].
    cold_start : int or None
        Deprecated spelling of ``pulls_per_arm`` (a :class:`DeprecationWarning`).
    **policy_options
        For ``"thompson"``: ``prior``, ``forgetting``, ``discount`` (as in
        :class:`~speechbandit.ThompsonSampling`); for ``"klucb"``: ``c``.

    Examples
    --------
    >>> from speechbandit.sim import paper_environment, simulate
    >>> result = simulate("thompson", paper_environment("R_u"), replications=200, seed=1)
    >>> result.chosen.shape
    (200, 480)
    >>> result.best_arm, result.most_chosen_arm
    ('FC', 'FC')
    >>> result.mean_regret < simulate("uniform", paper_environment("R_u"), seed=1).mean_regret
    True
    """
    if not isinstance(environment, Environment):
        raise InvalidArgumentError(
            f"environment must provide arms, draw_contexts, probabilities, context_at and "
            f"mean_rates, got {environment!r}"
        )
    arms = tuple(environment.arms)
    if len(arms) > np.iinfo(np.int16).max:
        raise InvalidArgumentError(f"at most {np.iinfo(np.int16).max} arms, got {len(arms)}")
    rounds = int(_COUNT("rounds", rounds))
    pulls = _pulls(pulls_per_arm, cold_start)
    replications = int(_POSITIVE("replications", replications))
    delay = int(_COUNT("delay", delay))
    workers = int(_POSITIVE("workers", workers))
    robots = int(_POSITIVE("robots", robots))
    shared = check_flag("shared", shared)
    cold_start_per_robot = check_flag("cold_start_per_robot", cold_start_per_robot)
    if chunk_size is None:
        chunk_size = min(1000, max(250, math.ceil(replications / 2)))
    chunk_size = int(_POSITIVE("chunk_size", chunk_size))
    missing = _MISSING("missing", missing)
    total = len(arms) * pulls + rounds
    if total < 1:
        raise InvalidArgumentError(
            "a replication needs at least one decision (rounds or pulls_per_arm)"
        )
    if replications * total > MAX_DECISIONS:
        raise InvalidArgumentError(
            f"replications x decisions per replication is {replications * total:,}; "
            f"one call simulates at most {MAX_DECISIONS:,} decisions"
        )
    chunk_bytes = min(chunk_size, replications) * total * _BYTES_PER_DECISION
    if chunk_bytes > MAX_CHUNK_BYTES:
        raise InvalidArgumentError(
            f"{total:,} decisions per replication in chunks of {min(chunk_size, replications):,} "
            f"replications would hold about {chunk_bytes / 1024**3:,.1f} GiB at once; at most "
            f"{MAX_CHUNK_BYTES // 1024**3} GiB: give fewer rounds or pulls_per_arm, or a "
            "smaller chunk_size"
        )
    if progress is not None and not callable(progress):
        raise InvalidArgumentError(f"progress must be callable or None, got {progress!r}")
    if isinstance(policy, str) and policy in CONTEXTUAL_POLICY_NAMES:
        from .contextual import simulate_contextual

        if robots != 1:
            raise InvalidArgumentError(
                f"robots= simulates a fleet of context-free policies; {policy} runs one robot"
            )
        return simulate_contextual(
            policy, environment, rounds=rounds, cold_start=pulls,
            replications=replications, seed=_seed_sequence(seed), delay=delay,
            missing=float(missing), workers=workers, chunk_size=chunk_size,
            progress=progress, options=policy_options,
        )  # fmt: skip
    if isinstance(policy, str) and policy not in POLICY_NAMES:
        # A registered kind without a vectorized twin: the policy object itself runs.
        label = policy
        policy = _kind_factory(policy, environment, policy_options)
        options = {}
    elif isinstance(policy, str):
        options = _options(policy, arms, policy_options)
        label = policy
    elif callable(policy):
        if policy_options:
            raise InvalidArgumentError(
                f"options {', '.join(sorted(policy_options))} are for named policies; "
                "set them in the factory"
            )
        options = {}
        label = getattr(policy, "__name__", type(policy).__name__)
        if cold_start_per_robot and shared and robots > 1:
            raise InvalidArgumentError(
                "cold_start_per_robot=True with a shared posterior runs named policies only "
                f"({', '.join(POLICY_NAMES)})"
            )
    else:
        raise InvalidArgumentError(
            f"policy must be a kind ({', '.join(POLICY_NAMES)}) or a factory "
            f"(arms, seed) -> Policy, got {policy!r}"
        )
    sequence = _seed_sequence(seed)
    sizes = [chunk_size] * (replications // chunk_size)
    if replications % chunk_size:
        sizes.append(replications % chunk_size)
    seeds = sequence.spawn(len(sizes))
    job = _Job(
        policy,
        environment,
        pulls,
        total,
        delay,
        float(missing),
        options,
        robots,
        shared,
        cold_start_per_robot and robots > 1,
    )
    if workers > 1 and len(sizes) > 1:
        try:
            pickle.dumps(job)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise InvalidArgumentError(
                "to run on several workers the factory and the environment must be "
                f"picklable (module-level functions and classes, say): {exc}"
            ) from exc
    chunks = run_chunks(_run_chunk, job, sizes, seeds, workers, progress)
    busy: dict[int, float] = {}
    for chunk in chunks:
        busy[chunk.worker] = busy.get(chunk.worker, 0.0) + chunk.seconds
    posteriors = all(chunk.alpha is not None for chunk in chunks)
    mean_rates = environment.mean_rates(total)
    return SimulationResult(
        arms=arms,
        policy=label,
        environment=repr(environment),
        options={key: _plain(value) for key, value in policy_options.items()},
        rounds=rounds,
        pulls_per_arm=pulls,
        delay=delay,
        missing=float(missing),
        # The entropy reproduces the run unless the sequence was itself spawned.
        seed=sequence.entropy if not sequence.spawn_key else None,
        chunk_size=chunk_size,
        workers=workers,
        chosen=_join([c.chosen for c in chunks]),
        rewards=_join([c.rewards for c in chunks]),
        observed=_join([c.observed for c in chunks]),
        regret=_join([c.regret for c in chunks]),
        alpha=_join([c.alpha for c in chunks if c.alpha is not None]) if posteriors else None,
        beta=_join([c.beta for c in chunks if c.beta is not None]) if posteriors else None,
        mean_rates=mean_rates,
        seconds=max(busy.values()),
        robots=robots,
        shared=shared,
    )


def _join(parts: list[npt.NDArray[Any]]) -> npt.NDArray[Any]:
    """The chunks' arrays stacked by replication (a lone chunk's array as it is)."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def _plain(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return repr(value)
