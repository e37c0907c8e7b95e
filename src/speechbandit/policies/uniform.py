"""Uniform random choice: the field study's baseline."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any, ClassVar, Never

from ..arms import Arm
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
)

__all__ = ["Uniform"]


class Uniform(ArmSet):
    """Chooses every (allowed) arm with equal probability and learns nothing.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, Uniform
    >>> policy = Uniform(SPEECH_ARMS, seed=1)
    >>> policy.propensities()["SC"]
    0.16666666666666666
    >>> policy.select(allowed=["SC", "SD"]).name in {"SC", "SD"}
    True
    """

    kind: ClassVar[str] = "uniform"
    stored_aliases: ClassVar[tuple[str, ...]] = ("Uniform",)

    def __init__(self, arms: Iterable[Arm], *positional: Never, seed: Seed = None) -> None:
        refuse_positional("Uniform", positional)
        self._set_arms(arms)
        self._rng = make_rng(seed)

    def __repr__(self) -> str:
        return f"Uniform(arms=[{', '.join(a.name for a in self._arms)}])"

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """An allowed arm, uniformly at random."""
        check_context(context)
        positions = self._allowed(allowed)
        if positions is None:
            return self._arms[int(self._rng.integers(len(self._arms)))]
        return self._arms[positions[int(self._rng.integers(len(positions)))]]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """1/K for each of the K allowed arms, by arm name."""
        check_context(context)
        chosen = self._positions(allowed)
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i in chosen:
            result[self._arms[i].name] = 1.0 / len(chosen)
        return result

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Check the arm, reward and timestamp; uniform choice learns nothing from them."""
        self._index(arm)
        check_reward(reward)
        check_context(context)
        check_timestamp(timestamp)

    def _grow(self, arm: Arm) -> None:
        pass

    def _shrink(self, position: int) -> None:
        pass

    def _state(self) -> dict[str, Any]:
        return {"rng": rng_to_dict(self._rng)}

    def _load_state(self, state: Mapping[str, Any]) -> None:
        self._rng = rng_from_dict(state.get("rng"))
