"""Posterior summaries of each arm: mean, interval, probability of being best, regret.

With a Beta prior and 0/1 rewards, arm ``a`` has the posterior
``Beta(alpha0 + successes_a, beta0 + failures_a)``.  The probability that each
arm is best is exact (:func:`speechbandit.propensity.thompson_propensities`),
and the expected regret of committing to the leader (the arm with the largest
posterior mean) is ``E[max_a theta_a] - E[theta_leader]``, with
``E[max] = integral_0^1 (1 - prod_a F_a(x)) dx`` by adaptive quadrature.

Examples
--------
>>> summary = summarize_counts({"SC": (44, 18), "NC": (98, 62), "ND": (240, 146)})
>>> summary.leader
'NC'
>>> [(a.arm, round(a.mean, 3), round(a.prob_best, 3)) for a in summary.arms]
[('SC', 0.413, 0.002), ('NC', 0.63, 0.654), ('ND', 0.607, 0.344)]
>>> round(summary.expected_regret, 4)
0.0135
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import attrs
import numpy as np
import numpy.typing as npt
from scipy import integrate, special

from ..beta import Beta
from ..checks import check_text
from ..errors import InvalidArgumentError
from ..propensity import thompson_propensities
from .interaction_table import InteractionTable

__all__ = [
    "ArmPosterior",
    "PosteriorSummary",
    "arm_counts",
    "expected_maximum",
    "posterior_summary",
    "summarize_counts",
]


@attrs.frozen
class ArmPosterior:
    """One arm's posterior and what it says."""

    arm: str
    n: int
    successes: float
    posterior: Beta
    mean: float
    lower: float
    upper: float
    prob_best: float


@attrs.frozen
class PosteriorSummary:
    """Posteriors of every arm, the leader, and the regret of committing to it."""

    arms: tuple[ArmPosterior, ...]
    leader: str
    expected_regret: float
    level: float

    def by_arm(self) -> dict[str, ArmPosterior]:
        """The arms' summaries keyed by arm name."""
        return {a.arm: a for a in self.arms}


def expected_maximum(alpha: npt.ArrayLike, beta: npt.ArrayLike) -> float:
    """``E[max_a theta_a]`` for independent ``theta_a ~ Beta(alpha_a, beta_a)``.

    Examples
    --------
    >>> round(expected_maximum([1.0, 1.0], [1.0, 1.0]), 6)  # max of two uniforms
    0.666667
    """
    a = np.asarray(alpha, dtype=np.float64)
    b = np.asarray(beta, dtype=np.float64)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise InvalidArgumentError("alpha and beta must be non-empty 1-D arrays of equal length")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(a > 0) and np.all(b > 0)):
        raise InvalidArgumentError("Beta parameters must be finite and > 0")

    def tail(x: float) -> float:
        return float(1.0 - np.prod(special.betainc(a, b, x)))

    # Break the range where the densities live, so quad cannot step over a narrow peak.
    marks = np.concatenate([special.betaincinv(a, b, q) for q in (1e-9, 0.01, 0.5, 0.99)])
    points = np.unique(np.clip(marks, 0.0, 1.0))
    points = points[(points > 0.0) & (points < 1.0)]
    value, _ = integrate.quad(tail, 0.0, 1.0, points=points, limit=500, epsabs=1e-12)
    return float(value)


def summarize_counts(
    counts: Mapping[str, tuple[int, float]],
    *,
    prior: tuple[float, float] = (1.0, 1.0),
    level: float = 0.95,
) -> PosteriorSummary:
    """Summarise arms given ``{arm: (trials, successes)}``.

    Parameters
    ----------
    counts : Mapping[str, tuple[int, float]]
        Trials and successes per arm (at least one arm); successes are the sum of the
        rewards, a fraction for a graded or composite signal (the fractional update
        ``Beta(alpha0 + s, beta0 + n - s)`` the policies make).
    prior : tuple of float
        The Beta prior ``(alpha0, beta0)`` of every arm.
    level : float
        Probability mass of the equal-tailed credible interval.
    """
    if not counts:
        raise InvalidArgumentError("need at least one arm")
    if not 0 < level < 1:
        raise InvalidArgumentError(f"level must be in (0, 1), got {level!r}")
    alpha0, beta0 = prior
    if not (math.isfinite(alpha0) and math.isfinite(beta0) and alpha0 > 0 and beta0 > 0):
        raise InvalidArgumentError(f"prior parameters must be finite and > 0, got {prior!r}")
    names = list(counts)
    for name, (n, s) in counts.items():
        if not (
            isinstance(n, int)
            and isinstance(s, (int, float))
            and not isinstance(s, bool)
            and 0 <= s <= n
        ):
            raise InvalidArgumentError(
                f"arm {name!r}: need whole trials and 0 <= successes <= trials"
            )
    alpha = np.array([alpha0 + counts[k][1] for k in names], dtype=np.float64)
    beta = np.array([beta0 + counts[k][0] - counts[k][1] for k in names], dtype=np.float64)
    best = thompson_propensities(alpha, beta)
    means = alpha / (alpha + beta)
    leader = int(np.argmax(means))
    regret = max(0.0, expected_maximum(alpha, beta) - float(means[leader]))
    arms = []
    for i, name in enumerate(names):
        posterior = Beta(float(alpha[i]), float(beta[i]))
        lower, upper = posterior.interval(level)
        arms.append(
            ArmPosterior(
                arm=name,
                n=counts[name][0],
                successes=counts[name][1],
                posterior=posterior,
                mean=float(means[i]),
                lower=float(lower),
                upper=float(upper),
                prob_best=float(best[i]),
            )
        )
    return PosteriorSummary(
        arms=tuple(arms), leader=names[leader], expected_regret=regret, level=level
    )


def arm_counts(
    table: InteractionTable, signal: str, arms: Sequence[str] | None = None
) -> dict[str, tuple[int, float]]:
    """``{arm: (scored trials, sum of rewards)}`` under ``signal`` over the rows of ``table``."""
    table.check_signal(signal)
    names = table.arm_names if arms is None else arms
    counts: dict[str, tuple[int, float]] = {name: (0, 0) for name in names}
    for row in table:
        score = row.rewards[signal]
        if score is None or row.arm not in counts:
            continue
        n, s = counts[row.arm]
        counts[row.arm] = (n + 1, s + score)
    return counts


def posterior_summary(
    table: InteractionTable,
    condition: str,
    *,
    signal: str | None = None,
    fraction: float = 1.0,
    prior: tuple[float, float] = (1.0, 1.0),
    level: float = 0.95,
) -> PosteriorSummary:
    """Posterior summary of one condition's data (cold start and bandit phases).

    Parameters
    ----------
    table : InteractionTable
        The interaction table.
    condition : str
        ``"R_u"``, ``"R_c"``, ``"R_t"`` or ``"uniform"``.
    signal : str, optional
        The reward scored; defaults to the condition's own (required for ``"uniform"``).
    fraction : float
        Use only the first ``fraction`` of the condition's rows in time order
        (the paper's Figure 4 shows half and all of the data).
    prior, level
        As in :func:`summarize_counts`.
    """
    check_text("condition", condition)
    if signal is None:
        if condition == "uniform":
            raise InvalidArgumentError("the uniform condition needs a reward signal")
        signal = condition
    if not 0 < fraction <= 1:
        raise InvalidArgumentError(f"fraction must be in (0, 1], got {fraction!r}")
    data = table.select(condition=condition)
    if not len(data):
        raise InvalidArgumentError(f"no rows of condition {condition!r}")
    cut = max(1, math.ceil(fraction * len(data)))
    rows = InteractionTable(data[:cut])
    return summarize_counts(arm_counts(rows, signal, table.arm_names), prior=prior, level=level)
