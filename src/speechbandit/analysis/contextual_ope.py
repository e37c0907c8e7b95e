"""Off-policy evaluation of (contextual) learning policies from one logged deployment.

The paper's uniform condition is the log that makes this possible: every arm
was tried in every context with a known probability.  Given such a log (or any
log with its propensities), :func:`evaluate_factories` estimates what a policy
would earn per visitor if it had been deployed instead, for any policy with the
library's protocol -- ``select(context=, allowed=)``, ``update(arm, reward,
context=)`` and ``propensities(context=, allowed=) -> {arm name: p}`` -- built
by a *factory* (a function of no arguments returning a fresh policy):
context-free Thompson sampling, the contextual policies
(``LogisticThompson``, ``StratifiedThompson``, ``LinUCB``) or
:class:`BestArmPerContext`, the best fixed arm per context.

Cross-fitting keeps a policy from being scored on the rows it learnt from: the
log is split into ``folds`` parts (seeded); for each part a fresh policy learns
from the other parts (``update`` with the logged arm, reward and context, in log
order) and its ``propensities`` on the part's contexts give the target
probabilities ``pi_i(a)``.  With those, IPS, SNIPS and DR (the Firth-penalised
arm x context reward model of :mod:`.ope`) are computed as in
:func:`~speechbandit.analysis.ope.bootstrap_estimates`, with seeded percentile
bootstrap intervals over log rows (the training is not resampled, so the
intervals leave out the variation of what the policy learnt).

Examples
--------
>>> import numpy as np
>>> from speechbandit import NamedArm, ThompsonSampling
>>> from speechbandit.analysis import InteractionTable
>>> rng = np.random.default_rng(0)
>>> rows = []
>>> for _ in range(400):
...     crowd, arm = str(rng.choice(["no", "yes"])), str(rng.choice(["A", "B"]))
...     win = (arm == "A") == (crowd == "no")  # A wins alone, B in a crowd
...     rows.append({"arm": arm, "phase": "uniform", "condition": "uniform",
...                  "R_u": int(win), "crowd": crowd, "propensity": 0.5})
>>> log = InteractionTable.from_rows(rows)
>>> arms = [NamedArm("A"), NamedArm("B")]
>>> values = evaluate_factories(log, {
...     "Thompson sampling": lambda: ThompsonSampling(arms, seed=1),
...     "best arm per context": lambda: BestArmPerContext(arms),
... }, signal="R_u", n_bootstrap=100, seed=2)
>>> [(v.target, round(v.snips.value, 2)) for v in values]
[('Thompson sampling', 0.51), ('best arm per context', 1.0)]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import attrs
import numpy as np

from ..checks import check_text, number
from ..errors import InvalidArgumentError
from .interaction_table import Interaction, InteractionTable
from .ope import Estimate, _log_arrays, bootstrap_estimates, reward_model

__all__ = [
    "BestArmPerContext",
    "ContextualPolicy",
    "FreshPolicy",
    "PolicyValue",
    "evaluate_factories",
    "row_context",
]


@runtime_checkable
class ContextualPolicy(Protocol):
    """What :func:`evaluate_factories` needs of a policy (the library's policy protocol)."""

    def select(self, context: Any = None, *, allowed: Any = None) -> Any: ...

    def update(
        self, arm: Any, reward: float, *, context: Any = None, timestamp: Any = None
    ) -> None: ...

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]: ...


#: A function of no arguments that returns a fresh policy (the simulator's
#: ``(arms, seed)`` factory is :data:`speechbandit.sim.PolicyFactory`).
FreshPolicy = Callable[[], ContextualPolicy]


def __getattr__(name: str) -> Any:
    if name == "PolicyFactory":  # one name, one call shape: this one is FreshPolicy now
        import warnings

        warnings.warn(
            "speechbandit.analysis.contextual_ope.PolicyFactory is renamed FreshPolicy "
            "(speechbandit.sim.PolicyFactory is the (arms, seed) factory)",
            DeprecationWarning,
            stacklevel=2,
        )
        return FreshPolicy
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


@attrs.frozen
class PolicyValue:
    """IPS, SNIPS and DR estimates of a learning policy's value per visitor, cross-fitted."""

    target: str
    signal: str
    n: int
    folds: int
    effective_sample_size: float
    ips: Estimate
    snips: Estimate
    dr: Estimate
    level: float
    notes: tuple[str, ...] = ()


def _name(arm: Any) -> str:
    name = getattr(arm, "name", arm)
    if not isinstance(name, str):
        raise InvalidArgumentError(f"an arm must be an Arm or its name, got {arm!r}")
    return name


class BestArmPerContext:
    """Plays, in each context, the arm with the best posterior mean there (Beta(1, 1)).

    A stratum is the tuple of the context's values of ``by`` (default: every
    variable the context gives); a context never seen falls back to the arm that
    is best over all contexts.  It learns from ``update`` like a bandit policy
    but never explores: evaluated off-policy it is "the best fixed arm per
    context" that the log supports.  Ties share the probability evenly.

    Examples
    --------
    >>> from speechbandit import NamedArm
    >>> policy = BestArmPerContext([NamedArm("A"), NamedArm("B")])
    >>> policy.update("B", 1.0, context={"crowd": "yes"})
    >>> policy.propensities({"crowd": "yes"}), policy.select({"crowd": "no"}).name
    ({'A': 0.0, 'B': 1.0}, 'B')
    """

    def __init__(self, arms: Iterable[Any], *, by: Sequence[str] | None = None) -> None:
        self.arms = tuple(arms)
        self._names = [_name(arm) for arm in self.arms]
        if not self._names or len(set(self._names)) != len(self._names):
            raise InvalidArgumentError("'arms' must be distinct and at least one")
        self._by = None if by is None else tuple(check_text("by", b) for b in by)
        self._counts: dict[tuple[Any, ...], np.ndarray] = {}

    def _stratum(self, context: Mapping[str, Any] | None) -> tuple[Any, ...]:
        ctx = dict(context or {})
        keys = sorted(ctx) if self._by is None else self._by
        return tuple((key, ctx.get(key)) for key in keys)

    def update(
        self, arm: Any, reward: float, *, context: Any = None, timestamp: Any = None
    ) -> None:
        """Count one outcome of ``arm`` (an Arm or its name) in the context's stratum."""
        index = self._names.index(_name(arm))
        value = number(low=0, high=1)("reward", reward)
        for key in (self._stratum(context), ()):
            counts = self._counts.setdefault(key, np.zeros((len(self._names), 2)))
            counts[index] += (1.0, value)

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        """Probability 1 on the best arm of the stratum (shared evenly between ties)."""
        names = self._names if allowed is None else [_name(a) for a in allowed]
        counts = self._counts.get(self._stratum(context), self._counts.get(()))
        if counts is None:
            means = np.full(len(self._names), 0.5)
        else:
            means = (counts[:, 1] + 1.0) / (counts[:, 0] + 2.0)
        values = {n: float(means[self._names.index(n)]) for n in names}
        best = max(values.values())
        top = [n for n, v in values.items() if v >= best - 1e-12]
        return {n: (1.0 / len(top) if n in top else 0.0) for n in self._names}

    def select(self, context: Any = None, *, allowed: Any = None) -> Any:
        """The best arm of the context's stratum (the first of tied ones)."""
        probabilities = self.propensities(context, allowed=allowed)
        best = max(probabilities, key=lambda n: probabilities[n])
        return self.arms[self._names.index(best)]


def row_context(row: Interaction, columns: Sequence[str]) -> dict[str, Any]:
    """The row's context as a policy takes it: known values only, numbers as numbers."""
    context: dict[str, Any] = {}
    for column in columns:
        value = row.context.get(column)
        if value is None:
            continue  # an unknown variable is simply absent
        try:
            number_value = float(value)
        except ValueError:
            context[column] = value
        else:
            context[column] = number_value if math.isfinite(number_value) else value
    return context


def evaluate_factories(
    table: InteractionTable,
    factories: Mapping[str, FreshPolicy],
    *,
    signal: str,
    condition: str | None = None,
    context: Sequence[str] | None = None,
    folds: int = 5,
    n_bootstrap: int = 2000,
    level: float = 0.95,
    seed: int | np.random.Generator | None = 0,
) -> list[PolicyValue]:
    """Cross-fitted IPS, SNIPS and DR values of learning policies from one logged table.

    Parameters
    ----------
    table : InteractionTable
        The log; rows need a propensity (uniform rows without one get ``1/K``).
    factories : Mapping[str, callable]
        Name -> a function of no arguments returning a fresh policy over (a superset
        of) the log's arms, with ``update`` and ``propensities`` taking ``context=``.
    signal : str
        The reward learnt from and measured.
    condition : str, optional
        Restrict to one condition's rows (e.g. ``"uniform"``).
    context : Sequence[str], optional
        The context columns the policies see and the DR model uses (default: every
        context column of the table).
    folds : int
        Cross-fitting folds (at least 2).
    n_bootstrap, level, seed
        As in :func:`~speechbandit.analysis.ope.bootstrap_estimates`.
    """
    if not isinstance(factories, Mapping) or not factories:
        raise InvalidArgumentError("'factories' must map names to policy factories")
    folds = int(number(integer=True, low=2, high=1000)("folds", folds))
    rows, arms, mu, notes = _log_arrays(table, signal, condition)
    if len(rows) < folds:
        raise InvalidArgumentError(f"{len(rows)} scored rows are fewer than the {folds} folds")
    columns = list(table.context_columns if context is None else context)
    unknown = [c for c in columns if c not in table.context_columns]
    if unknown:
        raise InvalidArgumentError(f"no context column(s) {', '.join(unknown)} in the table")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = len(rows)
    fold_of = rng.permutation(n) % folds
    contexts = [row_context(row, columns) for row in rows]
    index = {a: i for i, a in enumerate(arms)}
    chosen = np.array([index[row.arm] for row in rows])
    rewards = np.array([row.rewards[signal] for row in rows], dtype=np.float64)
    dr_columns = [c for c in columns if all(row.context.get(c) for row in rows)]
    q = reward_model(rows, signal, arms, context=dr_columns, interactions=True)
    results = []
    for name, factory in factories.items():
        check_text("factories", name)
        if not callable(factory):
            raise InvalidArgumentError(f"factory {name!r} is not callable")
        pi = np.zeros((n, len(arms)))
        for fold in range(folds):
            policy = factory()
            if not isinstance(policy, ContextualPolicy):
                raise InvalidArgumentError(
                    f"factory {name!r} made {policy!r}, which lacks select/update/propensities"
                )
            for i in np.flatnonzero(fold_of != fold):
                policy.update(rows[i].arm, float(rewards[i]), context=contexts[i])
            for i in np.flatnonzero(fold_of == fold):
                probabilities = policy.propensities(context=contexts[i])
                outside = [a for a, p in probabilities.items() if a not in index and p > 0]
                if outside:
                    raise InvalidArgumentError(
                        f"policy {name!r} plays arm(s) {', '.join(sorted(outside))} that the "
                        "log never tried: the log says nothing about them"
                    )
                row = np.array([probabilities.get(a, 0.0) for a in arms], dtype=np.float64)
                total = float(row.sum())
                if not math.isfinite(total) or abs(total - 1.0) > 1e-6 or row.min() < 0:
                    raise InvalidArgumentError(
                        f"policy {name!r}'s propensities are not probabilities: {probabilities}"
                    )
                pi[i] = row / total
        found = bootstrap_estimates(
            chosen, rewards, mu, pi, q=q, n_bootstrap=n_bootstrap, level=level, seed=rng
        )
        w = pi[np.arange(n), chosen] / mu
        ess = float(w.sum() ** 2 / np.sum(w**2)) if np.any(w > 0) else 0.0
        results.append(
            PolicyValue(
                target=name,
                signal=signal,
                n=n,
                folds=folds,
                effective_sample_size=ess,
                ips=found["ips"],
                snips=found["snips"],
                dr=found["dr"],
                level=level,
                notes=tuple(notes),
            )
        )
    return results
