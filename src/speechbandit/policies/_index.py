"""What UCB1 and KL-UCB share: counts, sums, untried arms first, random ties."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any, Never

import numpy as np
import numpy.typing as npt

from ..arms import Arm
from ..checks import MAX_COUNT
from ..errors import InvalidArgumentError, StateFormatError
from ..protocols import Context
from ._base import (
    ArmSet,
    Seed,
    check_context,
    check_reward,
    check_timestamp,
    make_rng,
    refuse_positional,
    rng_from_dict,
    rng_to_dict,
    stored_floats,
)

FloatArray = npt.NDArray[np.float64]


class IndexPolicy(ArmSet):
    """Plays the arm of highest index; an arm never rewarded has index +inf."""

    def __init__(self, arms: Iterable[Arm], *positional: Never, seed: Seed = None) -> None:
        refuse_positional(type(self).__name__, positional)
        self._set_arms(arms)
        self._counts = [0.0] * len(self._arms)
        self._sums = [0.0] * len(self._arms)
        self._rng = make_rng(seed)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(arms=[{', '.join(a.name for a in self._arms)}])"

    def _index_values(self, means: FloatArray, counts: FloatArray, total: float) -> FloatArray:
        raise NotImplementedError

    def _leaders(self, allowed: Iterable[Arm | str] | None) -> list[int]:
        positions = self._positions(allowed)
        untried = [i for i in positions if self._counts[i] == 0]
        if untried:
            return untried
        counts = np.array([self._counts[i] for i in positions])
        means = np.array([self._sums[i] for i in positions]) / counts
        values = self._index_values(means, counts, float(sum(self._counts)))
        top = values.max()
        leaders = np.flatnonzero(values >= top - 1e-12 * max(1.0, abs(top))).tolist()
        return [positions[j] for j in leaders]

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """The arm of highest index among the allowed ones; ties at random."""
        check_context(context)
        leaders = self._leaders(allowed)
        pick = leaders[0] if len(leaders) == 1 else leaders[int(self._rng.integers(len(leaders)))]
        return self._arms[pick]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """1 for the leader, or shared equally between tied leaders; 0 elsewhere (by arm name)."""
        check_context(context)
        leaders = self._leaders(allowed)
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i in leaders:
            result[self._arms[i].name] = 1.0 / len(leaders)
        return result

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Count one reward in [0, 1] for ``arm`` (``timestamp`` is checked, then unused)."""
        i = self._index(arm)
        r = check_reward(reward)
        check_context(context)
        check_timestamp(timestamp)
        if self._counts[i] >= MAX_COUNT:
            raise InvalidArgumentError(
                f"arm {self._arms[i].name!r} has {MAX_COUNT} rewards, the most a policy counts"
            )
        self._counts[i] += 1.0
        self._sums[i] += r

    def mean(self, arm: Arm | str) -> float | None:
        """The mean reward of ``arm`` so far, or None if it has none."""
        i = self._index(arm)
        return None if self._counts[i] == 0 else self._sums[i] / self._counts[i]

    def count(self, arm: Arm | str) -> int:
        """How many rewards ``arm`` has received."""
        return int(self._counts[self._index(arm)])

    def _grow(self, arm: Arm) -> None:
        self._counts.append(0.0)
        self._sums.append(0.0)

    def _shrink(self, position: int) -> None:
        del self._counts[position]
        del self._sums[position]

    def _state(self) -> dict[str, Any]:
        return {
            "counts": list(self._counts),
            "sums": list(self._sums),
            "rng": rng_to_dict(self._rng),
        }

    def _load_state(self, state: Mapping[str, Any]) -> None:
        k = len(self._arms)
        counts = stored_floats(state, "counts", k, low=0.0, high=MAX_COUNT)
        sums = stored_floats(state, "sums", k, low=0.0, high=MAX_COUNT)
        if any(not c.is_integer() or s > c for c, s in zip(counts, sums, strict=True)):
            raise StateFormatError(
                "stored counts must be whole numbers and sums must satisfy 0 <= sum <= count"
            )
        self._counts, self._sums = counts, sums
        self._rng = rng_from_dict(state.get("rng"))
