"""The interfaces speechbandit is built on: policies, reward sources and robot drivers.

They are :class:`typing.Protocol` classes: anything with the right methods is
a policy or a reward source, no subclassing needed.
"""

from __future__ import annotations

import enum
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any, Final, Protocol, TypeVar, runtime_checkable

from .arms import Arm
from .beta import Beta

__all__ = [
    "NO_REWARD",
    "BayesianPolicy",
    "Context",
    "Driver",
    "NoReward",
    "PersistentPolicy",
    "Policy",
    "RewardSource",
]

#: What a policy may be told about the situation of one decision.
Context = Mapping[str, Any]


class NoReward(enum.Enum):
    """The type of :data:`NO_REWARD`."""

    NO_REWARD = "no reward"

    def __repr__(self) -> str:
        return "NO_REWARD"


#: The outcome of an interaction that yields no reward at all (the visitor
#: walked away without rating). It is missing data, not a failure: no policy
#: is updated with it.
NO_REWARD: Final = NoReward.NO_REWARD

ObservationT_contra = TypeVar("ObservationT_contra", contravariant=True)


@runtime_checkable
class Policy(Protocol):
    """Chooses arms and learns from their rewards, one decision at a time."""

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms the policy chooses between, in order."""
        ...

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Choose the arm for the next interaction.

        ``allowed`` restricts this one choice to a subset of the arms (no
        fast speech in a noisy crowd, say); an empty subset, or one naming an
        arm the policy does not have, is an error.
        """
        ...

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Learn that playing ``arm`` earned ``reward``, a number in [0, 1].

        ``context`` is the context the decision was made in (a contextual
        policy learns from it; the others check and ignore it); ``timestamp``
        is when the reward was earned (it matters to wall-clock forgetting),
        so a log replays exactly.
        """
        ...

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The probability that the next :meth:`select` returns each arm, by arm name."""
        ...


@runtime_checkable
class PersistentPolicy(Policy, Protocol):
    """A policy that can be stored, restored and given or relieved of arms.

    Every policy speechbandit ships is one; the ledger needs one.
    """

    @property
    def name(self) -> str:
        """The policy's kind, as stored (``"thompson"``; see each class's ``kind``)."""
        ...

    def config(self) -> dict[str, Any]:
        """What defines the policy, apart from what it has learnt (JSON-ready)."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The whole policy as a JSON-ready dict; ``policy_from_dict`` reads it."""
        ...

    def add_arm(self, arm: Arm) -> None:
        """Add an arm, as if never played."""
        ...

    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm and what was learnt about it."""
        ...


@runtime_checkable
class BayesianPolicy(Policy, Protocol):
    """A policy that keeps a Beta posterior per arm (Thompson sampling, a cold start around it)."""

    def posterior(self, arm: Arm | str) -> Beta:
        """The current posterior of ``arm``."""
        ...

    def posteriors(self) -> dict[str, Beta]:
        """Every arm's current posterior, by arm name."""
        ...


@runtime_checkable
class RewardSource(Protocol[ObservationT_contra]):
    """Turns what happened in one interaction into a reward.

    ``signal`` names the reward definition (``"R_u"``, ``"R_c"``, ...).
    :meth:`reward` returns a number in [0, 1] or :data:`NO_REWARD` when the
    interaction gave nothing to score.
    """

    @property
    def signal(self) -> str:
        """The name of the reward signal this source produces."""
        ...

    def reward(self, observation: ObservationT_contra) -> float | NoReward:
        """Score one interaction."""
        ...


@runtime_checkable
class Driver(Protocol):
    """A robot's body, as the robot loop moves it while it speaks: pose, eye LEDs, gestures.

    :class:`~speechbandit.adapters.sota.SotaDriver` is one; a driver for another
    robot needs only these members (no subclassing). A command a driver cannot
    carry out raises an :class:`~speechbandit.AdapterError` (or, in a dropping
    mode, returns False with a warning); a bad argument raises
    :class:`~speechbandit.InvalidArgumentError` before anything is sent.
    ``speechbandit.testing.check_driver`` checks all of it.
    """

    @property
    def axes(self) -> Mapping[str, tuple[float, float]]:
        """The axes :meth:`pose` moves, each with its (low, high) range in degrees."""
        ...

    def pose(self, *, duration_ms: int, **angles: float) -> bool:
        """Move some of :attr:`axes` to ``angles`` (degrees) over ``duration_ms``."""
        ...

    def leds(self, color: tuple[int, int, int]) -> bool:
        """Set the eyes' colour, (r, g, b) in 0..255."""
        ...

    def say_gestures(self, text: str, *, limit: int = 3) -> list[str]:
        """Queue the gestures the words of ``text`` call for (at most ``limit``); their names."""
        ...

    def close(self) -> None:
        """Let the robot go; idempotent, and every later command raises a ClosedError."""
        ...
