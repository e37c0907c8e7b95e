"""Off-policy evaluation: what another policy would have earned on a logged deployment.

A log row carries the arm chosen, the probability ``mu_i`` with which the
logging policy chose it (``propensity``), the reward and the context.  For a
target policy ``pi`` giving probabilities ``pi_i(a)``, with importance weight
``w_i = pi_i(a_i) / mu_i``:

* IPS (inverse propensity scoring): ``mean(w_i r_i)``, unbiased;
* SNIPS (self-normalised IPS): ``sum(w_i r_i) / sum(w_i)``, consistent, lower variance;
* DR (doubly robust): ``mean(sum_a pi_i(a) q(x_i, a) + w_i (r_i - q(x_i, a_i)))``
  with ``q`` a binomial GLM of the reward on arm and context (Firth-penalised,
  so separation cannot blow it up); unbiased if either ``q`` or ``mu`` is right.

Intervals are seeded percentile bootstraps over log rows (vectorised).  For logs
of uniform sampling, :func:`replay_estimate` runs a (learning) policy through the log and
keeps the rows where it agrees with the logged arm (Li et al. 2011).
:func:`reward_design` asks, of one log scored under several rewards, which arm
each reward would favour.

References
----------
Horvitz, D. G. and Thompson, D. J. (1952). A generalization of sampling without
replacement from a finite universe. JASA 47(260).
Swaminathan, A. and Joachims, T. (2015). The self-normalized estimator for
counterfactual learning. NeurIPS.
Dudik, M., Langford, J. and Li, L. (2011). Doubly robust policy evaluation and learning. ICML.
Li, L., Chu, W., Langford, J. and Wang, X. (2011). Unbiased offline evaluation of
contextual-bandit-based news article recommendation algorithms. WSDM.

Examples
--------
>>> from speechbandit.analysis.interaction_table import InteractionTable
>>> rows = [{"arm": a, "phase": "uniform", "condition": "uniform", "R_u": r,
...          "propensity": 0.5} for a, r in [("SC", 0), ("ND", 1), ("ND", 1), ("SC", 1)]]
>>> log = InteractionTable.from_rows(rows)
>>> result = evaluate_policy(log, always_target("ND"), signal="R_u", seed=0, n_bootstrap=200)
>>> result.ips.value, result.snips.value
(1.0, 1.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import attrs
import numpy as np
import numpy.typing as npt
from scipy import special

from .._deprecated import renamed_names
from ..errors import InvalidArgumentError
from ..propensity import thompson_propensities
from ..protocols import Policy
from .glm import aliased_columns, firth_logit
from .interaction_table import Interaction, InteractionTable
from .posterior import arm_counts, summarize_counts

__all__ = [
    "Estimate",
    "OPEResult",
    "ReplayResult",
    "RewardDesignRow",
    "TargetPolicy",
    "always_target",
    "bootstrap_estimates",
    "evaluate_policy",
    "replay_estimate",
    "reward_design",
    "reward_model",
    "thompson_target",
    "uniform_target",
]

Array = npt.NDArray[np.float64]
_CHUNK = 4_000_000


@attrs.frozen
class TargetPolicy:
    """A stationary target policy: fixed arm probabilities, the same in every context.

    Parameters
    ----------
    name : str
        How reports name it.
    probabilities : Mapping[str, float]
        Probability of each arm; arms not listed have probability 0.
    """

    name: str
    probabilities: Mapping[str, float]

    def __attrs_post_init__(self) -> None:
        values = list(self.probabilities.values())
        if not values or any(not math.isfinite(p) or p < 0 for p in values):
            raise InvalidArgumentError("target probabilities must be finite and >= 0")
        if abs(sum(values) - 1.0) > 1e-9:
            raise InvalidArgumentError(f"target probabilities sum to {sum(values)}, not 1")

    def matrix(self, arms: Sequence[str], n: int) -> Array:
        """``(n, len(arms))`` probabilities, one row per log row."""
        unknown = set(self.probabilities) - set(arms)
        if unknown and any(self.probabilities[a] > 0 for a in unknown):
            raise InvalidArgumentError(f"target {self.name!r} plays arms not in the log: {unknown}")
        row = np.array([self.probabilities.get(a, 0.0) for a in arms], dtype=np.float64)
        return np.tile(row, (n, 1))


def uniform_target(arms: Sequence[str]) -> TargetPolicy:
    """Uniform sampling over ``arms``."""
    if not arms or len(set(arms)) != len(arms):
        raise InvalidArgumentError("need distinct arm names")
    return TargetPolicy("uniform", {a: 1.0 / len(arms) for a in arms})


def always_target(arm: str) -> TargetPolicy:
    """Always play ``arm``."""
    return TargetPolicy(f"always {arm}", {arm: 1.0})


def thompson_target(
    counts: Mapping[str, tuple[int, float]], name: str, *, prior: tuple[float, float] = (1.0, 1.0)
) -> TargetPolicy:
    """Thompson sampling frozen at the posterior of ``counts`` ({arm: (trials, successes)}).

    Its probabilities are the exact probabilities that each arm's posterior draw is largest.
    """
    if not counts:
        raise InvalidArgumentError("need at least one arm")
    names = list(counts)
    for arm, (n, s) in counts.items():
        if not 0 <= s <= n:
            raise InvalidArgumentError(f"arm {arm!r}: need 0 <= successes <= trials")
    alpha = np.array([prior[0] + counts[a][1] for a in names])
    beta = np.array([prior[1] + counts[a][0] - counts[a][1] for a in names])
    probs = thompson_propensities(alpha, beta)
    return TargetPolicy(name, dict(zip(names, (float(p) for p in probs), strict=True)))


@attrs.frozen
class Estimate:
    """A point estimate with its bootstrap percentile interval."""

    value: float
    lower: float
    upper: float


@attrs.frozen
class OPEResult:
    """IPS, SNIPS and doubly-robust estimates of one target policy's value."""

    target: str
    signal: str
    n: int
    effective_sample_size: float
    ips: Estimate
    snips: Estimate
    dr: Estimate | None
    level: float
    notes: tuple[str, ...] = ()


def _bootstrap_means(
    parts: Sequence[Array], rng: np.random.Generator, n_bootstrap: int
) -> list[Array]:
    """Bootstrap sums of each array over the same resampled rows, chunked to bound memory."""
    n = parts[0].shape[0]
    per_chunk = max(1, _CHUNK // max(n, 1))
    sums: list[list[Array]] = [[] for _ in parts]
    done = 0
    while done < n_bootstrap:
        size = min(per_chunk, n_bootstrap - done)
        index = rng.integers(0, n, size=(size, n))
        for k, part in enumerate(parts):
            sums[k].append(part[index].sum(axis=1))
        done += size
    return [np.concatenate(s) for s in sums]


def bootstrap_estimates(
    chosen: npt.ArrayLike,
    rewards: npt.ArrayLike,
    propensities: npt.ArrayLike,
    target: npt.ArrayLike,
    *,
    q: npt.ArrayLike | None = None,
    n_bootstrap: int = 2000,
    level: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> dict[str, Estimate]:
    """IPS, SNIPS and (given ``q``) DR estimates with percentile bootstrap intervals.

    Parameters
    ----------
    chosen : array_like of int
        Index of the logged arm, per row.
    rewards : array_like
        Logged reward per row, in [0, 1].
    propensities : array_like
        Logging probability of the chosen arm, per row, in (0, 1].
    target : array_like
        ``(n, K)`` target probabilities per row and arm.
    q : array_like, optional
        ``(n, K)`` modelled expected reward per row and arm (for DR).
    n_bootstrap, level, seed
        Bootstrap replicates, interval level, and the seed of the resampling.

    Examples
    --------
    >>> import numpy as np
    >>> est = bootstrap_estimates([0, 1, 1, 0], [1, 0, 1, 1], [0.5] * 4,
    ...                           np.full((4, 2), 0.5), n_bootstrap=100, seed=1)
    >>> est["ips"].value, est["snips"].value
    (0.75, 0.75)
    """
    a = np.asarray(chosen)
    r = np.asarray(rewards, dtype=np.float64)
    mu = np.asarray(propensities, dtype=np.float64)
    pi = np.asarray(target, dtype=np.float64)
    n = r.shape[0]
    if n == 0:
        raise InvalidArgumentError("the log is empty")
    if a.shape != (n,) or mu.shape != (n,) or pi.ndim != 2 or pi.shape[0] != n:
        raise InvalidArgumentError("chosen, rewards, propensities and target rows must agree")
    if not np.issubdtype(a.dtype, np.integer) or a.min() < 0 or a.max() >= pi.shape[1]:
        raise InvalidArgumentError("chosen must hold arm indices into the target's columns")
    if not np.all(np.isfinite(r)) or r.min() < 0 or r.max() > 1:
        raise InvalidArgumentError("rewards must be finite and in [0, 1]")
    if not np.all(np.isfinite(mu)) or mu.min() <= 0 or mu.max() > 1:
        raise InvalidArgumentError("propensities must be in (0, 1]")
    if not np.all(np.isfinite(pi)) or pi.min() < 0 or np.any(np.abs(pi.sum(axis=1) - 1) > 1e-6):
        raise InvalidArgumentError("target rows must be probabilities summing to 1")
    if n_bootstrap < 10:
        raise InvalidArgumentError("n_bootstrap must be at least 10")
    if not 0 < level < 1:
        raise InvalidArgumentError(f"level must be in (0, 1), got {level!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    w = pi[np.arange(n), a] / mu
    parts = [w * r, w]
    dr_terms = None
    if q is not None:
        qq = np.asarray(q, dtype=np.float64)
        if qq.shape != pi.shape or not np.all(np.isfinite(qq)):
            raise InvalidArgumentError("q must be finite with the target's shape")
        dr_terms = (pi * qq).sum(axis=1) + w * (r - qq[np.arange(n), a])
        parts.append(dr_terms)
    boot = _bootstrap_means(parts, rng, n_bootstrap)
    tails = [100 * (1 - level) / 2, 100 * (1 + level) / 2]

    def estimate(value: float, replicates: Array) -> Estimate:
        lower, upper = np.percentile(replicates, tails)
        return Estimate(float(value), float(lower), float(upper))

    total_w = float(w.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        snips_boot = np.where(boot[1] > 0, boot[0] / boot[1], 0.0)
    result = {
        "ips": estimate(float(parts[0].mean()), boot[0] / n),
        "snips": estimate(float(parts[0].sum()) / total_w if total_w > 0 else 0.0, snips_boot),
    }
    if dr_terms is not None:
        result["dr"] = estimate(float(dr_terms.mean()), boot[2] / n)
    return result


def _context_design(rows: Sequence[Interaction], columns: Sequence[str]) -> Array:
    blocks = [np.ones((len(rows), 1))]
    for column in columns:
        values = [row.context.get(column) or "(missing)" for row in rows]
        levels = sorted(set(values))
        for level in levels[1:]:
            blocks.append(np.array([[v == level] for v in values], dtype=np.float64))
    return np.hstack(blocks)


def reward_model(
    rows: Sequence[Interaction],
    signal: str,
    arms: Sequence[str],
    *,
    context: Sequence[str] = (),
    interactions: bool = False,
) -> Array:
    """Fit a binomial GLM of the reward on arm (+ context) and predict ``(n, K)`` rewards.

    The design is one indicator per arm plus treatment-coded context columns (and,
    with ``interactions=True``, arm x context products); aliased columns are
    dropped and the fit is Firth-penalised, so every prediction is finite and in (0, 1).
    A graded or composite reward (values in [0, 1]) is fitted by the same penalised
    Bernoulli quasi-likelihood (``firth_logit(..., fractional=True)``).
    """
    if not rows:
        raise InvalidArgumentError("no rows to fit a reward model to")
    y = np.array([row.rewards[signal] for row in rows], dtype=np.float64)
    ctx = _context_design(rows, context)
    index = {a: i for i, a in enumerate(arms)}

    def design(arm_index: npt.NDArray[np.int_]) -> Array:
        onehot = np.zeros((len(rows), len(arms)))
        onehot[np.arange(len(rows)), arm_index] = 1.0
        blocks = [onehot, ctx[:, 1:]]
        if interactions and ctx.shape[1] > 1:
            blocks.append((onehot[:, :, None] * ctx[:, None, 1:]).reshape(len(rows), -1))
        return np.hstack(blocks)

    chosen = np.array([index[row.arm] for row in rows])
    x = design(chosen)
    keep = [j for j in range(x.shape[1]) if j not in set(aliased_columns(x))]
    fit = firth_logit(x[:, keep], y, fractional=True)
    predictions = np.empty((len(rows), len(arms)))
    for k in range(len(arms)):
        xk = design(np.full(len(rows), k))[:, keep]
        predictions[:, k] = special.expit(xk @ fit.coef)
    return predictions


def _log_arrays(
    table: InteractionTable, signal: str, condition: str | None
) -> tuple[list[Interaction], list[str], Array, list[str]]:
    table.check_signal(signal)
    data = table if condition is None else table.select(condition=condition)
    notes: list[str] = []
    rows = [row for row in data if row.rewards[signal] is not None]
    if len(rows) < len(data):
        notes.append(f"{len(data) - len(rows)} rows not scored under {signal} left out")
    if not rows:
        raise InvalidArgumentError(f"no rows scored under {signal}")
    arms = list(table.arm_names)
    mu = []
    uniform_arms = sorted({row.arm for row in data if row.phase == "uniform"})
    assumed = 0
    for row in rows:
        if row.propensity is not None:
            mu.append(row.propensity)
        elif row.phase == "uniform":
            mu.append(1.0 / len(uniform_arms))
            assumed += 1
        else:
            raise InvalidArgumentError(
                f"a {row.phase} row (arm {row.arm}) has no propensity: off-policy "
                "estimates need the logging probabilities"
            )
    if assumed:
        notes.append(f"{assumed} uniform rows without propensity: 1/{len(uniform_arms)} assumed")
    return rows, arms, np.array(mu), notes


def evaluate_policy(
    table: InteractionTable,
    target: TargetPolicy,
    *,
    signal: str,
    condition: str | None = None,
    context: Sequence[str] | None = None,
    n_bootstrap: int = 2000,
    level: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> OPEResult:
    """Estimate the value of ``target`` under reward ``signal`` from a logged table.

    Parameters
    ----------
    table : InteractionTable
        The log; rows need a propensity (uniform rows without one get ``1/K``).
    target : TargetPolicy
        The policy to evaluate.
    signal : str
        The reward whose expected value is estimated.
    condition : str, optional
        Restrict to one condition's rows (e.g. ``"uniform"``).
    context : Sequence[str], optional
        Context columns of the DR reward model (default: every context column
        annotated on all rows; ``()`` for arm only).
    n_bootstrap, level, seed
        As in :func:`bootstrap_estimates`.
    """
    rows, arms, mu, notes = _log_arrays(table, signal, condition)
    if context is None:
        context = [c for c in table.context_columns if all(r.context.get(c) for r in rows)]
    index = {a: i for i, a in enumerate(arms)}
    chosen = np.array([index[row.arm] for row in rows])
    rewards = np.array([row.rewards[signal] for row in rows], dtype=np.float64)
    pi = target.matrix(arms, len(rows))
    q = reward_model(rows, signal, arms, context=context)
    estimates = bootstrap_estimates(
        chosen, rewards, mu, pi, q=q, n_bootstrap=n_bootstrap, level=level, seed=seed
    )
    w = pi[np.arange(len(rows)), chosen] / mu
    ess = float(w.sum() ** 2 / np.sum(w**2)) if np.any(w > 0) else 0.0
    return OPEResult(
        target=target.name,
        signal=signal,
        n=len(rows),
        effective_sample_size=ess,
        ips=estimates["ips"],
        snips=estimates["snips"],
        dr=estimates.get("dr"),
        level=level,
        notes=tuple(notes),
    )


@attrs.frozen
class ReplayResult:
    """The replay estimate: mean measured reward over the rows the policy agreed with."""

    value: float
    se: float
    matches: int
    n: int
    learn_from: str
    measure: str


def replay_estimate(
    table: InteractionTable,
    policy: Policy,
    *,
    learn_from: str,
    measure: str | None = None,
    tolerance: float = 1e-6,
) -> ReplayResult:
    """Replay a (learning) policy through a uniform log (Li et al. 2011).

    At each row the policy chooses an arm (given the row's context); if it is the
    logged arm, the policy is updated with the row's ``learn_from`` reward and the
    ``measure`` reward is counted, otherwise the row is skipped.  Unbiased when
    the log chose arms uniformly at random, which is checked.

    Parameters
    ----------
    table : InteractionTable
        Uniform-sampling rows (phase ``uniform`` or equal propensities ``1/K``).
    policy : Policy
        A fresh policy over the log's arms; it is updated in place.
    learn_from, measure : str
        The reward the policy learns from and the one measured (default the same).

    Examples
    --------
    >>> from speechbandit import NamedArm, ThompsonSampling
    >>> from speechbandit.analysis.interaction_table import InteractionTable
    >>> rows = [{"arm": a, "phase": "uniform", "condition": "uniform", "R_c": int(a == "B")}
    ...         for a in "AB" * 50]
    >>> policy = ThompsonSampling([NamedArm("A"), NamedArm("B")], seed=3)
    >>> result = replay_estimate(InteractionTable.from_rows(rows), policy, learn_from="R_c")
    >>> result.value > 0.8, result.matches > 30
    (True, True)
    """
    measure = learn_from if measure is None else measure
    for signal in (learn_from, measure):
        table.check_signal(signal)
    rows = [
        r for r in table if r.rewards[learn_from] is not None and r.rewards[measure] is not None
    ]
    if not rows:
        raise InvalidArgumentError(f"no rows scored under both {learn_from} and {measure}")
    logged = sorted({r.arm for r in rows})
    names = {arm.name for arm in policy.arms}
    if not set(logged) <= names:
        raise InvalidArgumentError(f"the log has arms the policy lacks: {set(logged) - names}")
    k = len(names)
    for number, row in enumerate(rows, start=1):
        if row.propensity is None:
            uniform = row.phase == "uniform"
        else:
            uniform = abs(row.propensity - 1.0 / k) <= tolerance
        if not uniform:
            raise InvalidArgumentError(
                f"row {number} was not chosen uniformly over {k} arms: replay needs a uniform log"
            )
    gained: list[float] = []
    for row in rows:
        context: dict[str, Any] = dict(row.context)
        arm = policy.select(context=context)
        if arm.name != row.arm:
            continue
        policy.update(arm, float(row.rewards[learn_from] or 0))
        gained.append(float(row.rewards[measure] or 0))
    if not gained:
        return ReplayResult(math.nan, math.nan, 0, len(rows), learn_from, measure)
    values = np.array(gained)
    se = float(values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else math.nan
    return ReplayResult(float(values.mean()), se, len(values), len(rows), learn_from, measure)


@attrs.frozen
class RewardDesignRow:
    """Under one reward: each arm's estimated value and the arm that reward favours."""

    signal: str
    values: Mapping[str, Estimate]
    prob_best: Mapping[str, float]
    favoured: str


def reward_design(
    table: InteractionTable,
    *,
    condition: str = "uniform",
    n_bootstrap: int = 2000,
    level: float = 0.95,
    seed: int | None = 0,
) -> list[RewardDesignRow]:
    """Which arm each reward signal would favour, from one log scored under several.

    For every signal scored on the log, each arm's value (always playing it) is
    estimated by SNIPS with a bootstrap interval; ``prob_best`` is the posterior
    probability that the arm is best (Beta(1, 1) prior on the arm's counts), which
    is sound when the log sampled arms uniformly.
    """
    data = table.select(condition=condition)
    if not len(data):
        raise InvalidArgumentError(f"no rows of condition {condition!r}")
    rng = np.random.default_rng(seed)
    result = []
    for signal in data.scored_signals():
        values = {}
        for arm in table.arm_names:
            estimates = evaluate_policy(
                data,
                always_target(arm),
                signal=signal,
                n_bootstrap=n_bootstrap,
                level=level,
                seed=rng,
                context=(),
            )
            values[arm] = estimates.snips
        counts = {a: c for a, c in arm_counts(data, signal).items() if c[0] > 0}
        summary = summarize_counts(counts)
        prob = {a.arm: a.prob_best for a in summary.arms}
        favoured = max(values, key=lambda a: values[a].value)
        result.append(RewardDesignRow(signal, values, prob, favoured))
    return result


__getattr__ = renamed_names(__name__, globals(), {"replay": "replay_estimate"})
