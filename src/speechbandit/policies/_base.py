"""What every policy shares: its arm set, input checks, RNG and stored form."""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from typing import Any, Final

import numpy as np

from ..arms import Arm, arm_from_dict, arm_to_dict, check_arms
from ..checks import MAX_COUNT, number
from ..errors import InvalidArgumentError, InvalidRewardError, StateFormatError, UnknownArmError
from ._registry import Registered, init_parameters

FORMAT: Final = "speechbandit.policy"
FORMAT_VERSION: Final = 1

Seed = int | np.random.SeedSequence | np.random.Generator | None


#: Rewards are numbers in [0, 1].
REWARD: Final = number(low=0.0, high=1.0, error=InvalidRewardError)
#: A forgetting factor lambda in (0, 1].
FORGETTING: Final = number(low=0.0, high=1.0, low_open=True)
#: Seconds since the epoch.
TIMESTAMP: Final = number()
#: An integer seed: numpy takes any non-negative int; this one bound keeps it sane.
_SEED: Final = number(integer=True, low=0, high=2**128)
#: The bit generators a stored RNG state may name.
_BIT_GENERATORS: Final = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")


def check_reward(reward: object) -> float:
    """``reward`` as a float in [0, 1], or :class:`InvalidRewardError`."""
    if type(reward) is float and 0.0 <= reward <= 1.0:  # the hot path; NaN fails the range
        return reward
    return REWARD("reward", reward)


def check_timestamp(timestamp: float | datetime | None) -> float:
    """Seconds since the epoch from a number or an aware datetime; now for None."""
    if timestamp is None:
        return time.time()
    if isinstance(timestamp, datetime):
        if timestamp.tzinfo is None:
            raise InvalidArgumentError("timestamp datetimes must be timezone-aware (UTC, say)")
        return timestamp.timestamp()
    return TIMESTAMP("timestamp", timestamp)


def check_context(context: object) -> None:
    if context is not None and not isinstance(context, Mapping):
        raise InvalidArgumentError(f"context must be a mapping or None, got {context!r}")


def refuse_positional(owner: str, positional: tuple[object, ...]) -> None:
    """The error for arguments given by position where only keywords are taken."""
    if positional:
        raise InvalidArgumentError(
            f"{owner} takes seed and its options as keywords only (seed is keyword-only: "
            f"write {owner}(..., seed={positional[0]!r})); got {len(positional)} extra "
            "positional argument(s)"
        )


def make_rng(seed: Seed) -> np.random.Generator:
    """A generator from an int, a SeedSequence, an existing Generator or None."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None or isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise InvalidArgumentError(
            f"'seed' must be a non-negative int, a SeedSequence, a Generator or None, got {seed!r}"
        )
    return np.random.default_rng(_SEED.check("seed", seed))


def is_seed(value: object) -> bool:
    """Whether ``value`` looks like a seed (given where a seed does not belong)."""
    return isinstance(value, (np.random.Generator, np.random.SeedSequence)) or (
        isinstance(value, numbers.Integral) and not isinstance(value, bool)
    )


def rng_to_dict(rng: np.random.Generator) -> dict[str, Any]:
    return dict(rng.bit_generator.state)


def rng_from_dict(state: object) -> np.random.Generator:
    """A generator in a stored state; :class:`StateFormatError` for anything tampered with."""
    if not isinstance(state, Mapping) or state.get("bit_generator") not in _BIT_GENERATORS:
        raise StateFormatError(f"malformed stored RNG state {state!r}")
    try:
        bit_generator = getattr(np.random, state["bit_generator"])()
        bit_generator.state = dict(state)
        ok = _same_state(bit_generator.state, state)
    except Exception as exc:  # numpy raises many kinds for a bad state: all mean "malformed"
        raise StateFormatError(f"malformed stored RNG state {state!r}: {exc}") from exc
    if not ok:
        raise StateFormatError(f"malformed stored RNG state {state!r}: it does not round-trip")
    return np.random.Generator(bit_generator)


def _same_state(got: object, want: object) -> bool:
    """Whether a state read back equals the stored one (ints are not bools, arrays lists)."""
    if isinstance(want, Mapping):
        return (
            isinstance(got, Mapping)
            and set(got) == set(want)
            and all(_same_state(got[key], want[key]) for key in want)
        )
    if isinstance(got, np.ndarray):
        got = got.tolist()
    if isinstance(want, np.ndarray):
        want = want.tolist()
    if isinstance(want, list):
        return (
            isinstance(got, list)
            and len(got) == len(want)
            and all(_same_state(g, w) for g, w in zip(got, want, strict=True))
        )
    return type(got) is type(want) and got == want


class ArmSet(Registered):
    """The arms of a policy, found by value or by name.

    Policies keep per-arm state in lists parallel to :attr:`arms`; the
    subclass hooks :meth:`_grow` and :meth:`_shrink` keep them in step when an
    arm is added or removed. A subclass with a ``kind`` of its own is
    registered (:func:`~speechbandit.register_policy`).
    """

    _arms: list[Arm]
    _by_arm: dict[Arm, int]
    _by_name: dict[str, int]

    @property
    def name(self) -> str:
        """The policy's kind, as stored (``"thompson"``)."""
        return self.kind

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        """Keyword arguments that build this policy, for the conformance suite."""
        from ..arms import SPEECH_ARMS

        yield {"arms": SPEECH_ARMS, "seed": 1}

    def _set_arms(self, arms: Iterable[Arm]) -> None:
        self._arms = list(check_arms(arms))
        self._reindex()

    def _reindex(self) -> None:
        self._by_arm = {arm: i for i, arm in enumerate(self._arms)}
        self._by_name = {arm.name: i for i, arm in enumerate(self._arms)}
        # Arms and names in one dict, for the hot path of _index (an attrs arm never
        # equals a str, so the two kinds of key cannot collide).
        self._lookup: dict[object, int] = {}
        for i, arm in enumerate(self._arms):
            self._lookup[arm.name] = i
            self._lookup[arm] = i
        self._every = range(len(self._arms))

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in order."""
        return tuple(self._arms)

    def arm(self, name: str) -> Arm:
        """The arm called ``name``."""
        return self._arms[self._index(name)]

    def _index(self, arm: Arm | str) -> int:
        try:
            found = self._lookup.get(arm)
        except TypeError:  # unhashable
            found = None
        if found is not None:
            return found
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

    # -- the stored form, derived from __init__ ---------------------------------
    #
    # config() is __init__'s parameters but seed (scikit-learn's get_params), each read
    # from the attribute of its name; to_dict() is kind + config + _state(); from_dict()
    # builds cls(**config) and hands the state to _load_state(). A class writes only
    # _state() and _load_state(), and, for a parameter not stored as itself,
    # _config_value() and _load_config_value().

    def config(self) -> dict[str, Any]:
        """What defines this policy, apart from what it has learnt (JSON-ready).

        The ``__init__`` parameters but ``seed``, by name, each as stored.
        """
        return {name: self._config_value(name) for name in init_parameters(type(self))}

    def _config_value(self, name: str) -> Any:
        """The stored form of parameter ``name``: the attribute of that name, JSON-ready."""
        value = getattr(self, name)
        if name == "arms":
            return dump_arms(value)
        if name == "spec":
            return value.to_dict()
        return _plain(value)

    @classmethod
    def _load_config_value(cls, name: str, value: Any, arms: list[Arm]) -> Any:
        """The ``__init__`` argument a stored parameter stands for (the inverse of
        :meth:`_config_value`)."""
        if name == "spec":
            from ..context import ContextSpec

            return ContextSpec.from_dict(value)
        return value

    def _state(self) -> dict[str, Any]:
        """What the policy has learnt, RNG included (JSON-ready)."""
        raise NotImplementedError

    def _load_state(self, state: Mapping[str, Any]) -> None:
        """Take :meth:`_state`'s output back, every value checked (StateFormatError)."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The whole policy as a JSON-ready dict: its kind, config and learnt state."""
        return envelope(self.kind, self.config(), self._state())

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Any:
        """Rebuild a policy from :meth:`to_dict`; it continues exactly where it was.

        Anything malformed or out of range is a :class:`StateFormatError`.
        """
        aliases = cls.__dict__.get("stored_aliases", ())
        config, state = open_envelope(data, cls.kind, aliases[0] if aliases else None)
        policy = cls._from_config(config)
        policy._load_state(state)
        return policy

    @classmethod
    def _from_config(cls, config: Mapping[str, Any]) -> Any:
        """A fresh policy built from a stored config (StateFormatError if it cannot be)."""
        arms = load_arms(config.get("arms"))
        options: dict[str, Any] = {}
        try:
            for name in init_parameters(cls):
                if name == "arms":
                    continue
                if name not in config:
                    raise KeyError(name)
                options[name] = cls._load_config_value(name, config[name], arms)
            build: Any = cls
            return build(arms, **options)
        except (KeyError, TypeError, ValueError) as exc:
            raise StateFormatError(f"malformed stored {cls.__name__} config: {exc}") from exc


def _plain(value: Any) -> Any:
    """A configuration value as JSON holds it (tuples as lists)."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def envelope(policy: str, config: dict[str, Any], state: dict[str, Any]) -> dict[str, Any]:
    return {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "policy": policy,
        "config": config,
        "state": state,
    }


def open_envelope(
    data: object, policy: str, legacy: str | None = None
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The config and state of a stored ``policy`` (or its ``legacy`` name), checked.

    Stores written before policy kinds were kebab-case name the class
    (``"ThompsonSampling"``); they are read as the kind.
    """
    if not isinstance(data, Mapping):
        raise StateFormatError(f"a stored policy must be a mapping, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise StateFormatError(f"not a stored speechbandit policy (format {data.get('format')!r})")
    if data.get("version") != FORMAT_VERSION:
        raise StateFormatError(
            f"stored policy has format version {data.get('version')!r}; "
            f"this speechbandit reads version {FORMAT_VERSION}"
        )
    if data.get("policy") not in (policy, legacy):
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


def stored_floats(
    state: Mapping[str, Any],
    key: str,
    length: int,
    *,
    low: float = -math.inf,
    high: float = math.inf,
) -> list[float]:
    """``state[key]``: ``length`` finite JSON numbers in [low, high], else StateFormatError."""
    values = state.get(key)
    if (
        not isinstance(values, list)
        or len(values) != length
        or not all(_plain_number(v) and low <= v <= high for v in values)
    ):
        raise StateFormatError(
            f"stored {key!r} must be {length} finite numbers in [{low}, {high}], got {values!r}"
        )
    return [float(v) for v in values]


def _plain_number(value: object) -> bool:
    """A finite int or float as JSON gives them (no bool, no NaN, no overflowing int)."""
    if type(value) is float:
        return math.isfinite(value)
    if type(value) is int:
        return abs(value) <= 2**1023
    return False


def stored_count(value: object, what: str, *, high: int | None = None) -> int:
    """A stored whole number in [0, high] (``MAX_COUNT`` by default)."""
    limit = MAX_COUNT if high is None else high
    if type(value) is not int or not 0 <= value <= limit:
        raise StateFormatError(
            f"stored {what} must be a whole number in [0, {limit}], got {value!r}"
        )
    return value
