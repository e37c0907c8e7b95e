"""LinUCB with disjoint linear models (Li, Chu, Langford and Schapire 2010), a baseline."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from typing import Any, ClassVar

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..checks import number
from ..context import PAPER_CONTEXT, ContextSpec
from ..errors import StateFormatError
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
from ._contextual import FloatArray, LevelShares, PropensityEstimate, check_spec, stored_array
from ._registry import PolicyTags

__all__ = ["LinUCB"]

_ALPHA = number(low=0.0)
_RIDGE = number(low=0.0, low_open=True)


class LinUCB(ArmSet):
    """Plays the arm of highest upper confidence bound of a ridge regression per arm.

    Algorithm 1 of Li et al. (2010): per arm ``A = ridge I + sum x x'`` and
    ``b = sum r x`` over its rewards, ``theta = A^-1 b``, and the index
    ``theta . x + alpha sqrt(x' A^-1 x)`` for the design row ``x`` of the
    context (:meth:`ContextSpec.encode <speechbandit.context.ContextSpec.encode>`).
    Ties (within 1e-12) are broken at random. Missing variables are
    marginalised as :class:`~speechbandit.LogisticThompson` does.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    spec : ContextSpec
        The context variables (:data:`~speechbandit.context.PAPER_CONTEXT`).
    alpha : float
        The width of the confidence bonus (>= 0).
    ridge : float
        The ridge penalty, ``A``'s starting diagonal (> 0).
    seed : int, SeedSequence, Generator or None
        Breaks ties.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, LinUCB
    >>> policy = LinUCB(SPEECH_ARMS, alpha=0.5, seed=1)
    >>> visitor = {"group": "single"}
    >>> policy.update("ND", 0.0, context=visitor)
    >>> policy.propensities(visitor)["ND"]  # the five untried arms tie ahead of it
    0.0
    >>> policy.select(visitor).name != "ND"
    True
    """

    kind: ClassVar[str] = "linucb"
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(contextual=True)

    def __init__(
        self,
        arms: Iterable[Arm],
        spec: ContextSpec = PAPER_CONTEXT,
        *,
        alpha: float = 0.5,
        ridge: float = 1.0,
        seed: Seed = None,
    ) -> None:
        self._set_arms(arms)
        self._spec = check_spec(spec)
        self._alpha = _ALPHA("alpha", alpha)
        self._ridge = _RIDGE("ridge", ridge)
        k, d = len(self._arms), self._spec.dimension
        self._inverse = np.tile(np.eye(d) / self._ridge, (k, 1, 1))
        self._b = np.zeros((k, d))
        self._theta = np.zeros((k, d))
        self._shares = LevelShares(self._spec)
        self._rng = make_rng(seed)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"arms": SPEECH_ARMS, "spec": PAPER_CONTEXT, "seed": 0}
        yield {"arms": SPEECH_ARMS, "spec": PAPER_CONTEXT, "alpha": 2.0, "ridge": 0.5, "seed": 0}

    def __repr__(self) -> str:
        return (
            f"LinUCB(arms=[{', '.join(a.name for a in self._arms)}], spec={self._spec!r}, "
            f"alpha={self._alpha}, ridge={self._ridge})"
        )

    @property
    def spec(self) -> ContextSpec:
        """The context variables."""
        return self._spec

    def _index_values(self, context: Context | None) -> FloatArray:
        check_context(context)
        x = self._shares.row(context)[0]
        width = np.maximum((self._inverse @ x) @ x, 0.0)
        values: FloatArray = self._theta @ x + self._alpha * np.sqrt(width)
        return values

    def _leaders(self, context: Context | None, allowed: Iterable[Arm | str] | None) -> list[int]:
        values = self._index_values(context)
        positions = list(self._positions(allowed))
        chosen = values[positions]
        top = float(chosen.max())
        slack = 1e-12 * max(1.0, abs(top))
        return [positions[j] for j in np.flatnonzero(chosen >= top - slack).tolist()]

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """The allowed arm of highest upper confidence bound in ``context``; ties at random."""
        leaders = self._leaders(context, allowed)
        pick = leaders[0] if len(leaders) == 1 else leaders[int(self._rng.integers(len(leaders)))]
        return self._arms[pick]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """1 for the leader (shared equally between tied leaders), 0 elsewhere, by arm name."""
        leaders = self._leaders(context, allowed)
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i in leaders:
            result[self._arms[i].name] = 1.0 / len(leaders)
        return result

    def propensities_with_error(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> PropensityEstimate:
        """The exact :meth:`propensities`, with standard errors of 0."""
        values = self.propensities(context, allowed=allowed)
        return PropensityEstimate(values, dict.fromkeys(values, 0.0), 0)

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Add one reward in [0, 1] of ``arm`` in ``context`` to its ridge regression."""
        i = self._index(arm)
        r = check_reward(reward)
        check_context(context)
        if timestamp is not None:
            check_timestamp(timestamp)
        x, raw, known = self._shares.row(context)
        self._shares.add(raw, known)
        inverse = self._inverse[i]
        ax = inverse @ x
        self._inverse[i] = inverse - np.outer(ax, ax) / (1.0 + float(ax @ x))
        self._b[i] += r * x
        self._theta[i] = self._inverse[i] @ self._b[i]

    def estimate(self, arm: Arm | str, context: Context | None = None) -> float:
        """The ridge estimate ``theta . x`` of ``arm``'s reward in ``context``."""
        i = self._index(arm)
        check_context(context)
        return float(self._theta[i] @ self._shares.row(context)[0])

    def best_arm(self, context: Context | None = None) -> Arm:
        """The arm of highest ridge estimate in ``context`` (the greedy choice)."""
        check_context(context)
        x = self._shares.row(context)[0]
        return self._arms[int((self._theta @ x).argmax())]

    def _grow(self, arm: Arm) -> None:
        d = self._spec.dimension
        self._inverse = np.concatenate([self._inverse, (np.eye(d) / self._ridge)[None]])
        self._b = np.vstack([self._b, np.zeros((1, d))])
        self._theta = np.vstack([self._theta, np.zeros((1, d))])

    def _shrink(self, position: int) -> None:
        self._inverse = np.delete(self._inverse, position, axis=0)
        self._b = np.delete(self._b, position, axis=0)
        self._theta = np.delete(self._theta, position, axis=0)

    @property
    def alpha(self) -> float:
        """The width of the confidence bonus."""
        return self._alpha

    @property
    def ridge(self) -> float:
        """The ridge penalty."""
        return self._ridge

    def _state(self) -> dict[str, Any]:
        return {
            "inverse": self._inverse.tolist(),
            "b": self._b.tolist(),
            "level_shares": self._shares.to_dict(),
            "rng": rng_to_dict(self._rng),
        }

    def _load_state(self, state: Mapping[str, Any]) -> None:
        k, d = len(self._arms), self._spec.dimension
        self._inverse = stored_array(state, "inverse", (k, d, d))
        self._b = stored_array(state, "b", (k, d))
        pairs = zip(self._inverse, self._b, strict=True)
        self._theta = np.array([inv @ b for inv, b in pairs])
        self._theta.shape = (k, d)
        self._shares.load(state.get("level_shares"))
        self._rng = rng_from_dict(state.get("rng", {}))
        if not all(math.isfinite(v) for v in self._theta.ravel().tolist()):
            raise StateFormatError("stored LinUCB state gives a non-finite estimate")
