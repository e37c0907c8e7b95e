"""What every policy shares: its arm set, input checks, RNG and stored form."""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime
from typing import Any, Final

import numpy as np

from ..arms import Arm, arm_from_dict, arm_to_dict, check_arms
from ..errors import InvalidArgumentError, InvalidRewardError, StateFormatError, UnknownArmError

FORMAT: Final = "speechbandit.policy"
FORMAT_VERSION: Final = 1

Seed = int | np.random.SeedSequence | np.random.Generator | None


def check_reward(reward: object) -> float:
    """``reward`` as a float in [0, 1], or :class:`InvalidRewardError`."""
    if type(reward) is float and 0.0 <= reward <= 1.0:  # the hot path; NaN fails the range
        return reward
    if isinstance(reward, bool) or not isinstance(reward, numbers.Real):
        raise InvalidRewardError(f"a reward must be a number in [0, 1], got {reward!r}")
    value = float(reward)
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise InvalidRewardError(f"a reward must be a finite number in [0, 1], got {reward!r}")
    return value


def check_timestamp(timestamp: float | datetime | None) -> float:
    """Seconds since the epoch from a number or an aware datetime; now for None."""
    if timestamp is None:
        return time.time()
    if isinstance(timestamp, datetime):
        if timestamp.tzinfo is None:
            raise InvalidArgumentError("timestamp datetimes must be timezone-aware (UTC, say)")
        return timestamp.timestamp()
    if isinstance(timestamp, bool) or not isinstance(timestamp, numbers.Real):
        raise InvalidArgumentError(f"timestamp must be seconds or a datetime, got {timestamp!r}")
    value = float(timestamp)
    if not math.isfinite(value):
        raise InvalidArgumentError(f"timestamp must be finite, got {timestamp!r}")
    return value


def check_context(context: object) -> None:
    if context is not None and not isinstance(context, Mapping):
        raise InvalidArgumentError(f"context must be a mapping or None, got {context!r}")


def make_rng(seed: Seed) -> np.random.Generator:
    """A generator from an int, a SeedSequence, an existing Generator or None."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InvalidArgumentError(
            f"seed must be a non-negative int, a SeedSequence, a Generator or None, got {seed!r}"
        )
    return np.random.default_rng(int(seed))


def rng_to_dict(rng: np.random.Generator) -> dict[str, Any]:
    return dict(rng.bit_generator.state)


def rng_from_dict(state: Mapping[str, Any]) -> np.random.Generator:
    try:
        bit_generator = getattr(np.random, state["bit_generator"])()
        bit_generator.state = dict(state)
    except (KeyError, AttributeError, TypeError, ValueError) as exc:
        raise StateFormatError(f"malformed stored RNG state {state!r}: {exc}") from exc
    return np.random.Generator(bit_generator)


def check_probability(name: str, value: object, *, low_open: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidArgumentError(f"{name} must be a number in (0, 1], got {value!r}")
    number = float(value)
    if not math.isfinite(number) or not 0.0 < number <= 1.0:
        raise InvalidArgumentError(f"{name} must be in (0, 1], got {value!r}")
    return number


class ArmSet:
    """The arms of a policy, found by value or by name.

    Policies keep per-arm state in lists parallel to :attr:`arms`; the
    subclass hooks :meth:`_grow` and :meth:`_shrink` keep them in step when an
    arm is added or removed.
    """

    _arms: list[Arm]
    _by_arm: dict[Arm, int]
    _by_name: dict[str, int]

    def _set_arms(self, arms: Iterable[Arm]) -> None:
        self._arms = list(check_arms(arms))
        self._reindex()

    def _reindex(self) -> None:
        self._by_arm = {arm: i for i, arm in enumerate(self._arms)}
        self._by_name = {arm.name: i for i, arm in enumerate(self._arms)}

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in order."""
        return tuple(self._arms)

    def arm(self, name: str) -> Arm:
        """The arm called ``name``."""
        return self._arms[self._index(name)]

    def _index(self, arm: Arm | str) -> int:
        if isinstance(arm, str):
            position = self._by_name.get(arm)
        else:
            try:
                position = self._by_arm.get(arm)
            except TypeError:  # unhashable
                position = None
        if position is None:
            raise UnknownArmError(
                f"{arm!r} is not an arm of this policy; the arms are "
                + ", ".join(a.name for a in self._arms)
            )
        return position

    def _allowed(self, allowed: Iterable[Arm | str] | None) -> list[int] | None:
        """Positions of the allowed arms (sorted), or None for all of them."""
        if allowed is None:
            return None
        if isinstance(allowed, (str, bytes)) or not isinstance(allowed, Iterable):
            raise InvalidArgumentError(
                f"allowed must be a collection of arms or arm names, got {allowed!r}"
            )
        positions = sorted({self._index(arm) for arm in allowed})
        if not positions:
            raise InvalidArgumentError("allowed is empty: at least one arm must be allowed")
        return positions

    def _positions(self, allowed: Iterable[Arm | str] | None) -> Sequence[int]:
        """Positions of the allowed arms, all of them when ``allowed`` is None."""
        positions = self._allowed(allowed)
        return range(len(self._arms)) if positions is None else positions

    def add_arm(self, arm: Arm) -> None:
        """Add an arm; it starts as if never played."""
        checked = self._new_arm(arm)
        self._grow(checked)
        self._attach(checked)

    def _new_arm(self, arm: Arm) -> Arm:
        (checked,) = check_arms([arm])
        if checked.name in self._by_name:
            raise InvalidArgumentError(f"the policy already has an arm named {checked.name!r}")
        return checked

    def _attach(self, arm: Arm) -> None:
        self._arms.append(arm)
        self._reindex()

    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm and everything learnt about it."""
        position = self._index(arm)
        if len(self._arms) == 1:
            raise InvalidArgumentError("cannot remove the last arm of a policy")
        self._shrink(position)
        del self._arms[position]
        self._reindex()

    def _grow(self, arm: Arm) -> None:
        raise NotImplementedError

    def _shrink(self, position: int) -> None:
        raise NotImplementedError


def envelope(policy: str, config: dict[str, Any], state: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "policy": policy,
        "config": config,
        "state": state,
    }


def open_envelope(data: object, policy: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The config and state of a stored ``policy``, checked."""
    if not isinstance(data, Mapping):
        raise StateFormatError(f"a stored policy must be a mapping, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise StateFormatError(f"not a stored speechbandit policy (format {data.get('format')!r})")
    if data.get("version") != FORMAT_VERSION:
        raise StateFormatError(
            f"stored policy has format version {data.get('version')!r}; "
            f"this speechbandit reads version {FORMAT_VERSION}"
        )
    if data.get("policy") != policy:
        raise StateFormatError(f"stored policy is a {data.get('policy')!r}, not a {policy!r}")
    config, state = data.get("config"), data.get("state")
    if not isinstance(config, Mapping) or not isinstance(state, Mapping):
        raise StateFormatError("stored policy lacks its 'config' or 'state' mapping")
    return dict(config), dict(state)


def dump_arms(arms: Iterable[Arm]) -> list[dict[str, str]]:
    return [arm_to_dict(arm) for arm in arms]


def load_arms(data: object) -> list[Arm]:
    if not isinstance(data, list):
        raise StateFormatError(f"stored arms must be a list, got {data!r}")
    return [arm_from_dict(item) for item in data]


def stored_floats(state: Mapping[str, Any], key: str, length: int) -> list[float]:
    values = state.get(key)
    if (
        not isinstance(values, list)
        or len(values) != length
        or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
    ):
        raise StateFormatError(f"stored {key!r} must be {length} finite numbers, got {values!r}")
    return [float(v) for v in values]
