"""The simulation runner: many replications of a study, vectorized or one decision at a time.

Named policies (``"thompson"``, ``"ucb1"``, ``"klucb"``, ``"uniform"``) run
vectorized: every replication of a chunk advances one round at a time with
array operations. A factory ``(arms, seed) -> Policy`` runs any policy
through the public ``select``/``update`` API, one decision at a time.

Replications are split into chunks of ``chunk_size``; chunk ``i`` draws all
its randomness from ``SeedSequence(seed).spawn(n)[i]``, so a seed gives the
same result whatever the number of ``workers`` (processes) running the chunks.
"""

from __future__ import annotations

import inspect
import math
import multiprocessing
import numbers
import os
import pickle
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt

from ..arms import Arm
from ..errors import InvalidArgumentError
from ..policies import KLUCB, ColdStart, ThompsonSampling
from ..policies.klucb import klucb_index
from ..policies.ucb1 import ucb1_index
from ..protocols import PersistentPolicy, Policy
from .contextual import CONTEXTUAL_POLICY_NAMES
from .environments import Contexts, Environment
from .results import SimulationResult

__all__ = ["POLICY_NAMES", "PolicyFactory", "simulate"]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
PolicyFactory = Callable[[Sequence[Arm], int], Policy]
Progress = Callable[[float], None]

#: The policies the runner vectorizes.
POLICY_NAMES: Final = ("thompson", "ucb1", "klucb", "uniform")
_TINY: Final = float(np.finfo(np.float64).tiny)
_PROGRESS_EVERY: Final = 16


@attrs.frozen
class _Job:
    """Everything a chunk needs (picklable, sent to worker processes)."""

    policy: str | PolicyFactory
    environment: Environment
    cold_start: int
    total_rounds: int
    delay: int
    missing: float
    options: dict[str, Any]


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


class _Thompson:
    def __init__(self, size: int, k: int, rng: np.random.Generator, options: dict[str, Any]):
        self.rng = rng
        self.k = k
        self.alpha0 = np.asarray(options["alpha0"], dtype=np.float64)
        self.beta0 = np.asarray(options["beta0"], dtype=np.float64)
        self.alpha = np.tile(self.alpha0, (size, 1))
        self.beta = np.tile(self.beta0, (size, 1))
        # Flat views: one scatter-add per parameter is the cheapest update of one arm per row.
        self.flat_alpha = self.alpha.reshape(-1)
        self.flat_beta = self.beta.reshape(-1)
        self.offsets = np.arange(size, dtype=np.intp) * k
        self.forgetting = float(options["forgetting"])
        self.discount_all = options["discount"] == "all"

    def choose(self) -> IntArray:
        return np.asarray(self.rng.beta(self.alpha, self.beta).argmax(axis=1), dtype=np.intp)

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
            flat = (self.offsets if rows.size == self.offsets.size else rows * self.k) + arms
            np.add.at(self.flat_alpha, flat, rewards)
            np.add.at(self.flat_beta, flat, 1.0 - rewards)
        else:
            alpha[rows, arms] = np.maximum(lam * alpha[rows, arms] + rewards, _TINY)
            beta[rows, arms] = np.maximum(lam * beta[rows, arms] + (1.0 - rewards), _TINY)


class _Index:
    def __init__(self, size: int, k: int, rng: np.random.Generator, options: dict[str, Any]):
        self.rng = rng
        self.counts = np.zeros((size, k))
        self.sums = np.zeros((size, k))
        c = float(options.get("c", 0.0))
        kind = options["kind"]
        self.index: Callable[[FloatArray, FloatArray, FloatArray], FloatArray] = (
            ucb1_index if kind == "ucb1" else (lambda m, n, t: klucb_index(m, n, t, c))
        )

    def choose(self) -> IntArray:
        counts = self.counts
        untried = counts == 0.0
        safe = np.where(untried, 1.0, counts)
        total = counts.sum(axis=1, keepdims=True)
        values = self.index(self.sums / safe, safe, total)
        values[untried] = np.inf
        top = values.max(axis=1, keepdims=True)
        # The core's tie rule: leaders within 1e-12 (relative) of the top, one at random.
        slack = np.where(np.isinf(top), 0.0, 1e-12 * np.maximum(1.0, np.abs(top)))
        keys = np.where(values >= top - slack, self.rng.random(values.shape), -1.0)
        return np.asarray(keys.argmax(axis=1), dtype=np.intp)

    def learn(self, rows: IntArray, arms: IntArray, rewards: FloatArray) -> None:
        self.counts[rows, arms] += 1.0
        self.sums[rows, arms] += rewards


class _Uniform:
    def __init__(self, size: int, k: int, rng: np.random.Generator, options: dict[str, Any]):
        self.rng, self.size, self.k = rng, size, k

    def choose(self) -> IntArray:
        return self.rng.integers(self.k, size=self.size).astype(np.intp)

    def learn(self, rows: IntArray, arms: IntArray, rewards: FloatArray) -> None:
        pass


_VECTORIZED: Final[dict[str, Any]] = {
    "thompson": _Thompson,
    "ucb1": _Index,
    "klucb": _Index,
    "uniform": _Uniform,
}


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
    k, total, cold = len(env.arms), job.total_rounds, job.cold_start * len(env.arms)
    rng = np.random.default_rng(seed)
    order = _cold_order(rng, size, k, job.cold_start).T.copy() if cold else None
    contexts = env.draw_contexts(rng, size, total)
    # Round-major (T, R) arrays: each round reads and writes contiguous rows.
    uniforms = rng.random((total, size))
    observed = (
        rng.random((total, size)) >= job.missing
        if job.missing > 0
        else np.ones((total, size), dtype=np.bool_)
    )
    assert isinstance(job.policy, str)
    state = _VECTORIZED[job.policy](size, k, rng, job.options)
    chosen = np.empty((total, size), dtype=np.intp)
    rewards = np.empty((total, size), dtype=np.float64)
    regret = np.empty((total, size))
    rows = np.arange(size, dtype=np.intp)
    last_p: FloatArray | None = None
    best: Any = None
    delay, partial = job.delay, job.missing > 0
    start = time.perf_counter()
    for t in range(total):
        arms = order[t] if order is not None and t < cold else state.choose()
        p = env.probabilities(t, _at(contexts, t) if contexts else {})
        if p.ndim == 1:
            if p is not last_p:
                last_p, best = p, p.max()
            p_chosen = p[arms]
        else:
            best, p_chosen = p.max(axis=1), p[rows, arms]
        chosen[t] = arms
        np.less(uniforms[t], p_chosen, out=rewards[t], casting="unsafe")
        np.subtract(best, p_chosen, out=regret[t])
        s = t - delay
        if s >= 0:
            if partial:
                seen = observed[s]
                state.learn(rows[seen], chosen[s][seen], rewards[s][seen])
            else:
                state.learn(rows, chosen[s], rewards[s])
        if progress is not None and t % _PROGRESS_EVERY == 0:
            progress(t / total)
    seconds = time.perf_counter() - start
    alpha = getattr(state, "alpha", None)
    beta = getattr(state, "beta", None)
    return _Chunk(
        chosen.T.astype(np.int16),
        rewards.T.astype(np.int8),
        np.ascontiguousarray(observed.T),
        np.ascontiguousarray(regret.T),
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
    k, total, cold = len(arms), job.total_rounds, job.cold_start * len(arms)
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
        policy = _make_policy(factory, arms, int(policy_seed.generate_state(1)[0]))
        order: IntArray | None = None
        if cold and isinstance(policy, PersistentPolicy):
            policy = ColdStart(policy, job.cold_start, seed=cold_seed)
        elif cold:
            order = _cold_order(np.random.default_rng(cold_seed), 1, k, job.cold_start)[0]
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
        takes_context = _takes_context(policy)
        for t in range(total):
            context = env.context_at(contexts, 0, t) or None
            asked.append(context)
            if order is not None and t < cold:
                i = int(order[t])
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
                if takes_context:
                    policy.update(arms[played[s]], float(won[s]), context=asked[s])
                else:
                    policy.update(arms[played[s]], float(won[s]))
        chosen[j] = played
        rewards[j] = won
        posterior = getattr(policy, "posterior", None)
        if callable(posterior):
            try:
                for i, arm in enumerate(arms):
                    belief = posterior(arm)
                    alpha[j, i], beta[j, i] = belief.alpha, belief.beta
            except (InvalidArgumentError, AttributeError):
                pass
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


def _run_chunk(
    job: _Job, size: int, seed: np.random.SeedSequence, progress: Progress | None = None
) -> _Chunk:
    if isinstance(job.policy, str):
        return _vectorized_chunk(job, size, seed, progress)
    return _factory_chunk(job, size, seed, progress)


# -- checking the call ---------------------------------------------------------


def _whole(value: object, what: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise InvalidArgumentError(f"{what} must be a whole number >= {low}, got {value!r}")
    return int(value)


def _options(policy: str, arms: tuple[Arm, ...], options: Mapping[str, Any]) -> dict[str, Any]:
    allowed = {
        "thompson": {"prior", "forgetting", "discount"},
        "ucb1": set(),
        "klucb": {"c"},
        "uniform": set(),
    }[policy]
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
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InvalidArgumentError(f"seed must be a whole number >= 0 or None, got {seed!r}")
    return np.random.SeedSequence(int(seed))


def simulate(
    policy: str | PolicyFactory,
    environment: Environment,
    *,
    rounds: int = 450,
    cold_start: int = 5,
    replications: int = 1000,
    seed: int | np.random.SeedSequence | None = None,
    delay: int = 0,
    missing: float = 0.0,
    workers: int = 1,
    chunk_size: int | None = None,
    progress: Progress | None = None,
    **policy_options: Any,
) -> SimulationResult:
    """Run a study ``replications`` times and collect what happened.

    Every replication makes ``K * cold_start + rounds`` decisions, like the
    field study's 30 cold-start pulls and 450 rounds: first each arm
    ``cold_start`` times in a random order, then the policy's choices.
    Rewards are Bernoulli draws from the environment's probabilities; regret
    is the expected (pseudo-)regret against the best arm of each round and
    context.

    Parameters
    ----------
    policy : {"thompson", "ucb1", "klucb", "uniform"} or callable
        A named policy, run vectorized, or a factory ``(arms, seed) -> Policy``
        run one decision at a time through ``select`` and ``update`` (a
        persistent policy gets its cold start from :class:`~speechbandit.ColdStart`).
    environment : Environment
        Where rewards come from (:class:`BernoulliEnvironment`, ...).
    rounds : int
        Decisions after the cold start.
    cold_start : int
        Cold-start pulls per arm.
    replications : int
        Independent repetitions of the study.
    seed : int, SeedSequence or None
        The same seed and ``chunk_size`` give the same result, whatever ``workers``.
    delay : int
        The reward of a round reaches the policy ``delay`` rounds later (0: at once).
        Rewards due after the last round never arrive.
    missing : float in [0, 1)
        The probability that a visitor gives no reward at all: the policy
        learns nothing from that round (it still counts in cumulative reward).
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
    rounds = _whole(rounds, "rounds", 0)
    cold_start = _whole(cold_start, "cold_start", 0)
    replications = _whole(replications, "replications", 1)
    delay = _whole(delay, "delay", 0)
    workers = _whole(workers, "workers", 1)
    if chunk_size is None:
        chunk_size = min(1000, max(250, math.ceil(replications / 2)))
    chunk_size = _whole(chunk_size, "chunk_size", 1)
    if (
        isinstance(missing, bool)
        or not isinstance(missing, numbers.Real)
        or not math.isfinite(missing)
        or not 0.0 <= missing < 1.0
    ):
        raise InvalidArgumentError(f"missing must be a probability in [0, 1), got {missing!r}")
    total = len(arms) * cold_start + rounds
    if total < 1:
        raise InvalidArgumentError(
            "a replication needs at least one decision (rounds or cold_start)"
        )
    if progress is not None and not callable(progress):
        raise InvalidArgumentError(f"progress must be callable or None, got {progress!r}")
    if isinstance(policy, str) and policy in CONTEXTUAL_POLICY_NAMES:
        from .contextual import simulate_contextual

        return simulate_contextual(
            policy, environment, rounds=rounds, cold_start=cold_start,
            replications=replications, seed=_seed_sequence(seed), delay=delay,
            missing=float(missing), workers=workers, chunk_size=chunk_size,
            progress=progress, options=policy_options,
        )  # fmt: skip
    if isinstance(policy, str):
        if policy not in POLICY_NAMES:
            raise InvalidArgumentError(
                f"unknown policy {policy!r}; the named policies are "
                f"{', '.join(POLICY_NAMES + CONTEXTUAL_POLICY_NAMES)} "
                "(or pass a factory (arms, seed) -> Policy)"
            )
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
    else:
        raise InvalidArgumentError(f"policy must be a name or a factory, got {policy!r}")
    sequence = _seed_sequence(seed)
    sizes = [chunk_size] * (replications // chunk_size)
    if replications % chunk_size:
        sizes.append(replications % chunk_size)
    seeds = sequence.spawn(len(sizes))
    job = _Job(policy, environment, cold_start, total, delay, float(missing), options)
    if workers > 1 and len(sizes) > 1:
        try:
            pickle.dumps(job)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise InvalidArgumentError(
                "to run on several workers the factory and the environment must be "
                f"picklable (module-level functions and classes, say): {exc}"
            ) from exc
    chunks = _run(job, sizes, seeds, workers, progress)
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
        cold_start=cold_start,
        delay=delay,
        missing=float(missing),
        # The entropy reproduces the run unless the sequence was itself spawned.
        seed=sequence.entropy if not sequence.spawn_key else None,
        chunk_size=chunk_size,
        workers=workers,
        chosen=np.concatenate([c.chosen for c in chunks]),
        rewards=np.concatenate([c.rewards for c in chunks]),
        observed=np.concatenate([c.observed for c in chunks]),
        regret=np.concatenate([c.regret for c in chunks]),
        alpha=np.concatenate([c.alpha for c in chunks]) if posteriors else None,
        beta=np.concatenate([c.beta for c in chunks]) if posteriors else None,
        mean_rates=mean_rates,
        seconds=max(busy.values()),
    )


def _plain(value: Any) -> Any:
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    return repr(value)


def _worker_id(pause: float) -> int:
    time.sleep(pause)
    return os.getpid()


def _run(
    job: _Job,
    sizes: list[int],
    seeds: list[np.random.SeedSequence],
    workers: int,
    progress: Progress | None,
) -> list[_Chunk]:
    replications = sum(sizes)
    if workers == 1 or len(sizes) == 1:
        chunks: list[_Chunk] = []
        done = 0
        for size, seed in zip(sizes, seeds, strict=True):
            report = None
            if progress is not None:

                def report(fraction: float, done: int = done, size: int = size) -> None:
                    progress((done + fraction * size) / replications)

            chunks.append(_run_chunk(job, size, seed, report))
            done += size
            if progress is not None:
                progress(done / replications)
        return chunks
    # Spawned (not forked) workers: safe whatever threads the caller runs.
    context = multiprocessing.get_context("spawn")
    results: dict[int, _Chunk] = {}
    processes = min(workers, len(sizes))
    with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
        # Wait until every worker is up, so chunks are shared from the start.
        for _ in range(5):
            if len(set(pool.map(_worker_id, [0.05] * processes))) == processes:
                break
        futures = {
            pool.submit(_run_chunk, job, size, seed): i
            for i, (size, seed) in enumerate(zip(sizes, seeds, strict=True))
        }
        done = 0
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            done += sizes[i]
            if progress is not None:
                progress(done / replications)
    return [results[i] for i in range(len(sizes))]
