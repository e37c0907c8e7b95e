"""The field study's cold start: a uniform pre-allocation of pulls per arm."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from typing import Any, ClassVar, Final, Never

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..beta import Beta
from ..checks import number
from ..errors import InvalidArgumentError, StateFormatError, UnknownArmError
from ..protocols import BayesianPolicy, Context, PersistentPolicy
from ._base import (
    Seed,
    check_context,
    envelope,
    make_rng,
    open_envelope,
    refuse_positional,
    rng_from_dict,
    rng_to_dict,
    stored_count,
)
from ._registry import PolicyTags, Registered

__all__ = ["ColdStart"]

_PULLS: Final = number(integer=True, low=0)


class ColdStart(Registered):
    """Give every arm ``pulls_per_arm`` pulls first, then hand over to ``policy``.

    The first K x n selections play each of the K arms exactly n times, in a
    random order: each pull is drawn among the arms with pulls left, weighted
    by the pulls they have left, so a cold-start pull's propensity is
    ``remaining[a] / remaining_total``. Rewards go straight to the wrapped
    policy (that is how the cold start seeds its posteriors). Allocation
    counts pulls, not rewards, so delayed or missing rewards do not stall it.

    When ``allowed`` excludes every arm with pulls left, that one selection
    is the wrapped policy's. An arm added later gets its own ``n`` pulls.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, ColdStart, ThompsonSampling
    >>> policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=2, seed=1)
    >>> first = [policy.select().name for _ in range(12)]
    >>> sorted(first) == sorted(2 * ["SC", "SD", "NC", "ND", "FC", "FD"])
    True
    >>> policy.in_cold_start
    False
    """

    kind: ClassVar[str] = "cold-start"
    stored_aliases: ClassVar[tuple[str, ...]] = ("ColdStart",)
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(wraps=True)

    def __init__(
        self,
        policy: PersistentPolicy,
        pulls_per_arm: int = 5,
        *positional: Never,
        seed: Seed = None,
    ) -> None:
        refuse_positional("ColdStart", positional)
        if not isinstance(policy, PersistentPolicy):
            raise InvalidArgumentError(
                "ColdStart wraps a policy with to_dict, config, add_arm and remove_arm, "
                f"got {policy!r}"
            )
        pulls = _PULLS.check("pulls_per_arm", pulls_per_arm)
        self._rng: np.random.Generator = make_rng(seed)
        self._policy: PersistentPolicy = policy
        self._pulls: int = pulls
        self._remaining: dict[str, int] = {arm.name: self._pulls for arm in policy.arms}
        self._left = self._pulls * len(self._remaining)  # cold-start pulls left in all

    @property
    def _left(self) -> int:
        """Cold-start pulls left in all."""
        return self._pulls_left

    @_left.setter
    def _left(self, value: int) -> None:
        # Once the cold start is over, ColdStart only hands calls on: it binds the
        # wrapped policy's select and update on itself, so that a robot's decision
        # costs no wrapper frame (about a sixth of Thompson sampling's own work);
        # a pull added back (add_arm, a restored state) unbinds them. Both wrapper
        # methods check the context the wrapped policy checks anyway.
        self._pulls_left = value
        bound = vars(self)
        if value:
            bound.pop("select", None)
            bound.pop("update", None)
        else:
            bound["select"] = self._policy.select
            bound["update"] = self._policy.update

    def __repr__(self) -> str:
        return f"ColdStart({self._policy!r}, pulls_per_arm={self._pulls})"

    @property
    def name(self) -> str:
        """The policy's kind, as stored (``"cold-start"``)."""
        return self.kind

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        """Keyword arguments that build this policy (around a fresh inner policy)."""
        from .thompson import ThompsonSampling
        from .ucb1 import UCB1

        yield {"policy": ThompsonSampling(SPEECH_ARMS, seed=1), "pulls_per_arm": 2, "seed": 2}
        yield {"policy": UCB1(SPEECH_ARMS, seed=1), "pulls_per_arm": 1, "seed": 2}

    @property
    def policy(self) -> PersistentPolicy:
        """The wrapped policy."""
        return self._policy

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The wrapped policy's arms."""
        return self._policy.arms

    @property
    def pulls_per_arm(self) -> int:
        """How many cold-start pulls each arm gets."""
        return self._pulls

    def remaining(self) -> dict[str, int]:
        """Cold-start pulls each arm has left, by arm name."""
        return {arm.name: self._remaining[arm.name] for arm in self.arms}

    @property
    def in_cold_start(self) -> bool:
        """Whether any arm has cold-start pulls left."""
        return any(self._remaining.values())

    def _names(self, allowed: Iterable[Arm | str] | None) -> list[str]:
        arms = self._policy.arms
        if allowed is None:
            return [arm.name for arm in arms]
        if isinstance(allowed, (str, bytes)) or not isinstance(allowed, Iterable):
            raise InvalidArgumentError(
                f"allowed must be a collection of arms or arm names, got {allowed!r}"
            )
        by_name = {arm.name: arm for arm in arms}
        names = set()
        for item in allowed:
            name = item if isinstance(item, str) else getattr(item, "name", None)
            if (
                not isinstance(name, str)
                or name not in by_name
                or (not isinstance(item, str) and by_name[name] != item)
            ):
                raise UnknownArmError(
                    f"{item!r} is not an arm of this policy; the arms are " + ", ".join(by_name)
                )
            names.add(name)
        if not names:
            raise InvalidArgumentError("allowed is empty: at least one arm must be allowed")
        return [arm.name for arm in arms if arm.name in names]

    def _candidates(self, allowed: Iterable[Arm | str] | None) -> list[str]:
        return [name for name in self._names(allowed) if self._remaining[name] > 0]

    def is_cold_start(self, allowed: Iterable[Arm | str] | None = None) -> bool:
        """Whether the next :meth:`select` with this ``allowed`` is a cold-start pull."""
        return bool(self._candidates(allowed))

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """A cold-start pull while the allowed arms have some left, else the policy's choice."""
        if not self._left:  # the hot path after the cold start
            if context is not None:
                check_context(context)
            return self._policy.select(context, allowed=allowed)
        check_context(context)
        candidates = self._candidates(allowed)
        if not candidates:
            return self._policy.select(context, allowed=allowed)
        weights = [self._remaining[name] for name in candidates]
        point = int(self._rng.integers(sum(weights)))
        chosen = candidates[-1]
        for name, weight in zip(candidates, weights, strict=True):
            if point < weight:
                chosen = name
                break
            point -= weight
        self._remaining[chosen] -= 1
        self._left -= 1
        return next(arm for arm in self._policy.arms if arm.name == chosen)

    def note_pull(self, arm: Arm | str) -> None:
        """Count a cold-start pull of ``arm`` made elsewhere (another robot of a fleet).

        An arm with no pulls left is not counted again.
        """
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if not isinstance(name, str) or name not in self._remaining:
            raise UnknownArmError(f"{arm!r:.60} is not an arm of this policy")
        if self._remaining[name] > 0:
            self._remaining[name] -= 1
            self._left -= 1

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """remaining[a] / remaining_total during the cold start, else the policy's (by name)."""
        check_context(context)
        candidates = self._candidates(allowed)
        if not candidates:
            return self._policy.propensities(context, allowed=allowed)
        total = sum(self._remaining[name] for name in candidates)
        return {
            arm.name: (self._remaining[arm.name] / total if arm.name in candidates else 0.0)
            for arm in self._policy.arms
        }

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Pass the reward (with its context and timestamp) to the wrapped policy."""
        if context is not None:
            check_context(context)
        self._policy.update(arm, reward, context=context, timestamp=timestamp)

    def posterior(self, arm: Arm | str) -> Beta:
        """The wrapped policy's posterior of ``arm``."""
        return self._bayesian().posterior(arm)

    def posteriors(self) -> dict[str, Beta]:
        """The wrapped policy's posteriors, by arm name."""
        return self._bayesian().posteriors()

    def _bayesian(self) -> BayesianPolicy:
        if not isinstance(self._policy, BayesianPolicy):
            raise InvalidArgumentError(f"{type(self._policy).__name__} keeps no posterior")
        return self._policy

    def add_arm(self, arm: Arm, **options: Any) -> None:
        """Add an arm to the wrapped policy; it gets ``pulls_per_arm`` cold-start pulls."""
        self._policy.add_arm(arm, **options)
        self._remaining[arm.name] = self._pulls
        self._left += self._pulls

    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm, and its cold-start pulls left, from the wrapped policy."""
        (name,) = self._names([arm])  # UnknownArmError for anything not an arm of the policy
        self._policy.remove_arm(arm)
        self._left -= self._remaining.pop(name, 0)

    def config(self) -> dict[str, Any]:
        """What defines this policy, apart from what it has learnt (JSON-ready)."""
        return {
            "pulls_per_arm": self._pulls,
            "policy": self._policy.name,
            "policy_config": self._policy.config(),
        }

    def to_dict(self) -> dict[str, Any]:
        """The whole policy, wrapped policy included, as a JSON-ready dict."""
        state = {
            "remaining": dict(self._remaining),
            "rng": rng_to_dict(self._rng),
            "policy": self._policy.to_dict(),
        }
        return envelope(self.kind, self.config(), state)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ColdStart:
        """Rebuild a cold start and its wrapped policy from :meth:`to_dict`.

        Anything malformed or out of range is a :class:`StateFormatError`.
        """
        from . import policy_from_dict
        from ._registry import legacy_kinds

        config, state = open_envelope(data, cls.kind, "ColdStart")
        inner = policy_from_dict(state.get("policy"))
        pulls = stored_count(config.get("pulls_per_arm"), "pulls_per_arm")
        policy = cls(inner, pulls)
        remaining = state.get("remaining")
        names = {arm.name for arm in inner.arms}
        if (
            not isinstance(remaining, dict)
            or set(remaining) != names
            or not all(type(v) is int and 0 <= v <= pulls for v in remaining.values())
        ):
            raise StateFormatError(f"stored cold-start 'remaining' is malformed: {remaining!r}")
        policy._remaining = dict(remaining)
        policy._left = sum(policy._remaining.values())
        policy._rng = rng_from_dict(state.get("rng"))
        stored = dict(config)
        # Stores written before kinds were kebab-case name the inner policy's class.
        stored["policy"] = legacy_kinds().get(stored.get("policy"), stored.get("policy"))  # type: ignore[arg-type]
        if policy.config() != stored:
            raise StateFormatError("stored ColdStart config does not match its wrapped policy")
        return policy
