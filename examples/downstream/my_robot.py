"""A downstream project's own policy and reward source, built on speechbandit's protocols."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any

import numpy as np

from speechbandit import NO_REWARD, Arm, InvalidArgumentError, InvalidRewardError, UnknownArmError
from speechbandit.checks import number


class EpsilonGreedy:
    """Explores with probability max(floor, 1/sqrt(1 + plays)), else plays the best mean."""

    def __init__(self, arms: Iterable[Arm], *, floor: float = 0.05, seed: Any = None) -> None:
        self.arms = tuple(arms)
        self.floor = number(low=0.0, high=1.0)("floor", floor)
        self._rng = np.random.default_rng(seed)
        self._plays = {arm.name: 0 for arm in self.arms}
        self._wins = {arm.name: 0.0 for arm in self.arms}

    def _allowed(self, context: object, allowed: Any) -> list[str]:
        if context is not None and not isinstance(context, Mapping):
            raise InvalidArgumentError(f"context must be a mapping, got {context!r}")
        if allowed is None:
            return list(self._plays)
        if isinstance(allowed, (str, bytes)) or not isinstance(allowed, Iterable):
            raise InvalidArgumentError(f"allowed must be a collection of arms, got {allowed!r}")
        names = {a if isinstance(a, str) else getattr(a, "name", a) for a in allowed}
        if not names:
            raise InvalidArgumentError("allowed is empty")
        if unknown := names - set(self._plays):
            raise UnknownArmError(f"unknown arms {sorted(map(str, unknown))}")
        return [name for name in self._plays if name in names]

    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        names = self._allowed(context, allowed)
        explore = max(self.floor, 1 / math.sqrt(1 + sum(self._plays.values())))
        means = {n: self._wins[n] / self._plays[n] if self._plays[n] else 1.0 for n in names}
        best = [n for n in names if means[n] == max(means.values())]
        share = {n: explore / len(names) + (1 - explore) * (n in best) / len(best) for n in names}
        return {n: share.get(n, 0.0) for n in self._plays}

    def select(self, context: Any = None, *, allowed: Any = None) -> Arm:
        shares = self.propensities(context, allowed=allowed)
        weights = np.array(list(shares.values()))
        index = self._rng.choice(len(shares), p=weights / weights.sum())
        return self.arms[int(index)]

    def update(self, arm: Any, reward: Any, *, context: Any = None, timestamp: Any = None) -> None:
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if name not in self._plays:
            raise UnknownArmError(f"{arm!r} is not an arm of this policy")
        value = number(low=0.0, high=1.0, error=InvalidRewardError)("reward", reward)
        self._allowed(context, None)
        aware = isinstance(timestamp, datetime) and timestamp.tzinfo is not None
        seconds = isinstance(timestamp, numbers.Real) and math.isfinite(timestamp)
        if timestamp is not None and not (aware or seconds):
            raise InvalidArgumentError(f"timestamp must be seconds or aware, got {timestamp!r}")
        self._plays[name] += 1
        self._wins[name] += value


class Thumbs:
    """The tablet's thumbs: "up" is a success, "down" a failure, "skip" (or None) no reward."""

    signal = "thumbs"

    def reward(self, press: object) -> float | Any:
        if press in ("skip", None):
            return NO_REWARD
        if press not in ("up", "down"):
            raise InvalidArgumentError(f"a press is 'up', 'down', 'skip' or None, got {press!r}")
        return 1.0 if press == "up" else 0.0
