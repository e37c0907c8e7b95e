"""What each rating threshold would have learnt, off-policy, from one log with ratings.

The paper rewards a tablet rating of 6 or more of 7 (``R_u``); that threshold is
one choice among several (:class:`speechbandit.rewards.GradedRating` scales the
whole rating instead).  For every threshold ``k`` the binary reward
``1[rating >= k]`` can be computed on the same logged interactions, and with
the logged propensities the value of always playing each arm under that reward
is estimated without running a new study (IPS and SNIPS, as in :mod:`.ope`).
The arm with the highest SNIPS value is what a learner rewarded at ``k`` would
converge to; its value under the paper's threshold shows what choosing ``k``
instead of 6 would cost or gain in the paper's terms.

Examples
--------
>>> from speechbandit.analysis import InteractionTable
>>> rows = [{"arm": a, "phase": "uniform", "condition": "uniform", "rating": r,
...          "propensity": 0.5} for a, r in [("SC", 7), ("SC", 2), ("ND", 5), ("ND", 5)]]
>>> for row in rating_thresholds(InteractionTable.from_rows(rows), thresholds=[5, 6],
...                              n_bootstrap=50):
...     print(row.threshold, row.favoured, row.values["ND"].value, row.values["SC"].value)
5 ND 1.0 0.5
6 SC 0.0 0.5
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import attrs
import numpy as np

from ..checks import number
from ..errors import InvalidArgumentError
from .interaction_table import Interaction, InteractionTable
from .ope import Estimate, _log_arrays, bootstrap_estimates

__all__ = ["PAPER_THRESHOLD", "ThresholdRow", "rating_thresholds"]

#: The study's threshold: R_u is a rating of 6 or more.
PAPER_THRESHOLD = 6
_THRESHOLD = number(integer=True, low=2, high=7)


@attrs.frozen
class ThresholdRow:
    """Under the reward ``1[rating >= threshold]``: each arm's value and the favoured arm.

    ``values`` and ``ips`` are keyed by arm name (SNIPS and IPS estimates of always
    playing the arm, with bootstrap intervals); ``logged`` is the logged policy's own
    mean reward under this threshold; ``favoured_paper_value`` is the favoured arm's
    SNIPS value under the paper's threshold (6).
    """

    threshold: int
    n: int
    logged: float
    values: Mapping[str, Estimate]
    ips: Mapping[str, Estimate]
    favoured: str
    favoured_paper_value: float


def _signal(threshold: int) -> str:
    return f"rating>={threshold}"


def rating_thresholds(
    table: InteractionTable,
    *,
    thresholds: Iterable[int] = range(2, 8),
    condition: str | None = None,
    n_bootstrap: int = 2000,
    seed: int | np.random.Generator | None = 0,
) -> list[ThresholdRow]:
    """For each rating threshold, the off-policy value of each arm under ``1[rating >= k]``.

    Parameters
    ----------
    table : InteractionTable
        A log with ratings and logged propensities (uniform rows without one get 1/K).
    thresholds : Iterable[int]
        The thresholds ``k`` in 2..7 (default all of them).
    condition : str, optional
        Use only this condition's rows (default: every row with a rating).
    n_bootstrap, seed
        As in :func:`~speechbandit.analysis.ope.evaluate_policy`.
    """
    ks = sorted({int(_THRESHOLD("thresholds", k)) for k in thresholds})
    if not ks:
        raise InvalidArgumentError("'thresholds' must name at least one threshold in 2..7")
    data = table if condition is None else table.select(condition=condition)
    rated = [row for row in data if row.rating is not None]
    if not rated:
        raise InvalidArgumentError("no rated interactions: the thresholds need the 1-7 ratings")
    signals = [_signal(k) for k in sorted({*ks, PAPER_THRESHOLD})]

    def scored(row: Interaction) -> Interaction:
        assert row.rating is not None
        extra = {_signal(k): int(row.rating >= k) for k in sorted({*ks, PAPER_THRESHOLD})}
        return attrs.evolve(row, rewards={**row.rewards, **extra})

    log = InteractionTable([scored(row) for row in rated], signals=[*table.signals, *signals])
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    rows_used, arms, mu, _ = _log_arrays(log, _signal(PAPER_THRESHOLD), None)
    index = {a: i for i, a in enumerate(arms)}
    chosen = np.array([index[row.arm] for row in rows_used])

    def estimates(k: int) -> tuple[dict[str, Estimate], dict[str, Estimate]]:
        rewards = np.array([row.rewards[_signal(k)] for row in rows_used], dtype=np.float64)
        snips: dict[str, Estimate] = {}
        ips: dict[str, Estimate] = {}
        for i, arm in enumerate(arms):
            target = np.zeros((len(rows_used), len(arms)))
            target[:, i] = 1.0
            found = bootstrap_estimates(
                chosen, rewards, mu, target, n_bootstrap=n_bootstrap, seed=rng
            )
            snips[arm], ips[arm] = found["snips"], found["ips"]
        return snips, ips

    paper, paper_ips = estimates(PAPER_THRESHOLD)
    rows = []
    for k in ks:
        values, ips = estimates(k) if k != PAPER_THRESHOLD else (paper, paper_ips)
        favoured = max(arms, key=lambda a: values[a].value)
        rows.append(
            ThresholdRow(
                threshold=k,
                n=len(rated),
                logged=float(
                    np.asarray([r.rewards[_signal(k)] for r in log], dtype=np.float64).mean()
                ),
                values=values,
                ips=ips,
                favoured=favoured,
                favoured_paper_value=paper[favoured].value,
            )
        )
    return rows
