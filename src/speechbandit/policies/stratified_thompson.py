"""Beta-Bernoulli Thompson sampling per stratum of visitors, with partial pooling."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from typing import Any, ClassVar, Literal

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..beta import Beta
from ..checks import check_choice, number
from ..context import PAPER_CONTEXT, Categorical, ContextSpec
from ..errors import InvalidArgumentError, StateFormatError
from ..propensity import thompson_propensities
from ..protocols import Context
from ._base import (
    ArmSet,
    Seed,
    check_context,
    check_reward,
    check_timestamp,
    make_rng,
    rng_from_dict,
    rng_to_dict,
)
from ._contextual import (
    DEFAULT_SAMPLES,
    FloatArray,
    PropensityEstimate,
    check_samples,
    check_spec,
    monte_carlo_propensities,
    stored_array,
)
from ._registry import PolicyTags

__all__ = ["StratifiedThompson"]

Pooling = Literal["partial", "none"]
_STRENGTH = number(low=0.0, low_open=True)
_PARAMETER = number(low=0.0, low_open=True)


class StratifiedThompson(ArmSet):
    """One Beta posterior per stratum of visitors and arm; rare strata borrow from the rest.

    A stratum is one combination of the levels of the ``by`` variables
    (``group`` x ``motivation``: 8 strata). With ``pooling="none"`` every
    stratum is a separate Thompson sampler starting at ``prior``. With
    ``pooling="partial"`` a stratum's prior is what every *other* visitor
    taught, shrunk to at most ``strength`` pseudo-observations: with
    ``prior + (successes, failures)`` of the other strata having mean ``m``
    and weight ``n``, the stratum starts at ``Beta(t m, t (1 - m))`` with
    ``t = min(strength, n)``, and adds its own rewards. A rare stratum
    starts from the crowd's experience, and its own evidence takes over
    once it has more than ``strength`` visitors.

    Missing variables: the policy uses only what it knows. A decision for a
    visitor whose ``by`` variables are partly known merges every stratum
    that agrees with the known ones (none known: all visitors, which is
    context-free Thompson sampling). A reward for a visitor whose stratum is
    not fully known teaches the pool (and such merged decisions) only.

    Propensities are exact: the Beta quadrature of
    :func:`~speechbandit.thompson_propensities` on the stratum's posteriors.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    by : sequence of str or None
        The categorical variables of ``spec`` that define the strata (None: all of them).
    spec : ContextSpec
        The context variables (:data:`~speechbandit.context.PAPER_CONTEXT`).
    pooling : {"partial", "none"}
        Whether strata borrow strength from each other.
    strength : float
        The most pseudo-observations a stratum's pooled prior may weigh.
    prior : (alpha, beta)
        The prior before any visitor.
    seed : int, SeedSequence, Generator or None
        Where the randomness comes from.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, StratifiedThompson
    >>> policy = StratifiedThompson(SPEECH_ARMS, by=("group",), seed=3)
    >>> for _ in range(30):
    ...     policy.update("ND", 1.0, context={"group": "single"})
    >>> policy.posterior("ND", {"group": "single"})
    Beta(alpha=31.0, beta=1.0)
    >>> policy.posterior("ND", {"group": "group"})  # 30 others: 32 pseudo-visitors shrunk to 30
    Beta(alpha=29.0625, beta=0.9375)
    """

    kind: ClassVar[str] = "stratified-thompson"
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(contextual=True)

    def __init__(
        self,
        arms: Iterable[Arm],
        by: Sequence[str] | None = None,
        *,
        spec: ContextSpec = PAPER_CONTEXT,
        pooling: Pooling = "partial",
        strength: float = 30.0,
        prior: tuple[float, float] = (1.0, 1.0),
        seed: Seed = None,
    ) -> None:
        self._set_arms(arms)
        self._spec = check_spec(spec)
        categorical = [v.name for v in self._spec.variables if isinstance(v, Categorical)]
        if by is None:
            chosen = categorical
        else:
            if isinstance(by, str) or not isinstance(by, Sequence) or not by:
                raise InvalidArgumentError(
                    f"by must be a non-empty sequence of variable names, got {by!r}"
                )
            chosen = []
            for name in by:
                variable = self._spec.variable(name)
                if not isinstance(variable, Categorical):
                    raise InvalidArgumentError(
                        f"by names {name!r}, a continuous variable: strata need levels"
                    )
                if name in chosen:
                    raise InvalidArgumentError(f"by names {name!r} twice")
                chosen.append(name)
        if not chosen:
            raise InvalidArgumentError("the spec has no categorical variable to stratify by")
        self._by = tuple(chosen)
        names = self._spec.names
        self._slots = [names.index(name) for name in self._by]
        self._sizes = [len(self._spec.levels(name)) for name in self._by]
        self._strata = math.prod(self._sizes)
        self._pooling: Pooling = check_choice("pooling", pooling, ("partial", "none"))
        self._strength = _STRENGTH("strength", strength)
        if (
            not isinstance(prior, (tuple, list))
            or len(prior) != 2
            or not all(isinstance(v, numbers.Real) for v in prior)
        ):
            raise InvalidArgumentError(f"prior must be a pair (alpha, beta), got {prior!r}")
        self._prior = (_PARAMETER("prior alpha", prior[0]), _PARAMETER("prior beta", prior[1]))
        k = len(self._arms)
        # Rows 0 .. strata-1: the strata; the last row: rewards of visitors of unknown stratum.
        self._wins = np.zeros((self._strata + 1, k))
        self._losses = np.zeros((self._strata + 1, k))
        self._rng = make_rng(seed)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"arms": SPEECH_ARMS, "seed": 0}
        yield {
            "arms": SPEECH_ARMS,
            "by": ("group", "motivation"),
            "pooling": "none",
            "prior": (2.0, 2.0),
            "seed": 0,
        }

    def __repr__(self) -> str:
        return (
            f"StratifiedThompson(arms=[{', '.join(a.name for a in self._arms)}], "
            f"by={self._by!r}, pooling={self._pooling!r}, strength={self._strength})"
        )

    @property
    def by(self) -> tuple[str, ...]:
        """The variables that define the strata."""
        return self._by

    @property
    def strata(self) -> int:
        """The number of strata."""
        return self._strata

    @property
    def spec(self) -> ContextSpec:
        """The context variables."""
        return self._spec

    # -- strata ---------------------------------------------------------------

    def _known(self, context: Context | None) -> list[int | None]:
        check_context(context)
        indices = self._spec.level_indices(context)
        return [indices[slot] for slot in self._slots]

    def _stratum(self, levels: Sequence[int | None]) -> int | None:
        """The stratum's row, or None when some level is missing."""
        row = 0
        for level, size in zip(levels, self._sizes, strict=True):
            if level is None:
                return None
            row = row * size + level
        return row

    def _own(self, levels: Sequence[int | None]) -> tuple[FloatArray, FloatArray]:
        """Rewards of the visitors the decision treats as this visitor's peers."""
        row = self._stratum(levels)
        if row is not None:
            return self._wins[row], self._losses[row]
        if all(level is None for level in levels):
            return self._wins.sum(axis=0), self._losses.sum(axis=0)
        shape = (*self._sizes, len(self._arms))
        index = tuple(slice(None) if level is None else level for level in levels)
        wins = self._wins[:-1].reshape(shape)[index]
        losses = self._losses[:-1].reshape(shape)[index]
        axes = tuple(range(wins.ndim - 1))
        return wins.sum(axis=axes), losses.sum(axis=axes)

    def _parameters(self, levels: Sequence[int | None]) -> tuple[FloatArray, FloatArray]:
        wins, losses = self._own(levels)
        a0, b0 = self._prior
        if self._pooling == "none":
            return a0 + wins, b0 + losses
        other_wins = self._wins.sum(axis=0) - wins
        other_losses = self._losses.sum(axis=0) - losses
        alpha = a0 + np.maximum(other_wins, 0.0)
        beta = b0 + np.maximum(other_losses, 0.0)
        weight = alpha + beta
        keep = np.minimum(self._strength, weight) / weight
        return keep * alpha + wins, keep * beta + losses

    # -- choosing -----------------------------------------------------------

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Draw from each allowed arm's posterior in the visitor's stratum; play the largest."""
        alpha, beta = self._parameters(self._known(context))
        positions = self._allowed(allowed)
        if positions is None:
            return self._arms[int(self._rng.beta(alpha, beta).argmax())]
        draws = self._rng.beta(alpha[positions], beta[positions])
        return self._arms[positions[int(draws.argmax())]]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The exact probability that :meth:`select` returns each arm in ``context``, by name."""
        alpha, beta = self._parameters(self._known(context))
        positions = list(self._positions(allowed))
        shares = thompson_propensities(alpha[positions], beta[positions])
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i, share in zip(positions, shares.tolist(), strict=True):
            result[self._arms[i].name] = share
        return result

    def propensities_with_error(
        self,
        context: Context | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
        samples: int = DEFAULT_SAMPLES,
        seed: Seed = None,
    ) -> PropensityEstimate:
        """Monte Carlo propensities with standard errors (to check against the exact ones).

        The share of ``samples`` joint Beta draws each arm wins; the policy's
        RNG is untouched. :meth:`propensities` is exact.
        """
        alpha, beta = self._parameters(self._known(context))
        positions = list(self._positions(allowed))
        n = check_samples(samples)
        rng = make_rng(seed)
        a, b = alpha[positions], beta[positions]

        def draw(size: int) -> FloatArray:
            out: FloatArray = rng.beta(a, b, size=(size, a.size))
            return out

        shares, errors = monte_carlo_propensities(draw, len(positions), n)
        values = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        spread = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for j, i in enumerate(positions):
            values[self._arms[i].name] = float(shares[j])
            spread[self._arms[i].name] = float(errors[j])
        return PropensityEstimate(values, spread, n)

    # -- learning -----------------------------------------------------------

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Count one reward in [0, 1] for ``arm`` in the visitor's stratum."""
        i = self._index(arm)
        r = check_reward(reward)
        levels = self._known(context)
        if timestamp is not None:
            check_timestamp(timestamp)
        row = self._stratum(levels)
        if row is None:
            row = self._strata
        self._wins[row, i] += r
        self._losses[row, i] += 1.0 - r

    # -- reading ------------------------------------------------------------

    def posterior(self, arm: Arm | str, context: Context | None = None) -> Beta:
        """The Beta posterior of ``arm`` for a visitor in ``context`` (None: all visitors)."""
        i = self._index(arm)
        alpha, beta = self._parameters(self._known(context))
        return Beta(float(alpha[i]), float(beta[i]))

    def posteriors(self, context: Context | None = None) -> dict[str, Beta]:
        """Every arm's posterior in ``context``, by arm name."""
        alpha, beta = self._parameters(self._known(context))
        return {
            arm.name: Beta(float(a), float(b))
            for arm, a, b in zip(self._arms, alpha, beta, strict=True)
        }

    def best_arm(self, context: Context | None = None) -> Arm:
        """The arm of highest posterior mean in ``context`` (the greedy choice)."""
        alpha, beta = self._parameters(self._known(context))
        return self._arms[int((alpha / (alpha + beta)).argmax())]

    # -- arms ---------------------------------------------------------------

    def _grow(self, arm: Arm) -> None:
        self._wins = np.hstack([self._wins, np.zeros((self._strata + 1, 1))])
        self._losses = np.hstack([self._losses, np.zeros((self._strata + 1, 1))])

    def _shrink(self, position: int) -> None:
        self._wins = np.delete(self._wins, position, axis=1)
        self._losses = np.delete(self._losses, position, axis=1)

    # -- stored form --------------------------------------------------------

    @property
    def pooling(self) -> Pooling:
        """Whether strata borrow strength from each other: ``"partial"`` or ``"none"``."""
        return self._pooling

    @property
    def strength(self) -> float:
        """The most pseudo-observations a stratum's pooled prior may weigh."""
        return self._strength

    @property
    def prior(self) -> tuple[float, float]:
        """The prior (alpha, beta) before any visitor."""
        return self._prior

    def _state(self) -> dict[str, Any]:
        return {
            "wins": self._wins.tolist(),
            "losses": self._losses.tolist(),
            "rng": rng_to_dict(self._rng),
        }

    def _load_state(self, state: Mapping[str, Any]) -> None:
        shape = (self._strata + 1, len(self._arms))
        self._wins = stored_array(state, "wins", shape)
        self._losses = stored_array(state, "losses", shape)
        if (self._wins < 0).any() or (self._losses < 0).any():
            raise StateFormatError("stored wins and losses must be >= 0")
        self._rng = rng_from_dict(state.get("rng", {}))
