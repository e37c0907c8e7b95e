"""The robot layer's exceptions (drawn in the tree of :mod:`speechbandit.errors`)."""

from __future__ import annotations

from ..errors import ClosedError, InvalidArgumentError

__all__ = [
    "ConfigError",
    "EncounterClosedError",
    "RobotBusyError",
    "RobotClosedError",
    "UndecidedError",
]


class ConfigError(InvalidArgumentError):
    """A ``robot.toml`` that cannot be used; the message names the file, table and key."""


class RobotBusyError(InvalidArgumentError):
    """:meth:`Robot.begin` was called while another encounter is still open."""


class EncounterClosedError(ClosedError):
    """An encounter was used after it was closed."""


class RobotClosedError(ClosedError):
    """A robot was used after it was closed."""


class UndecidedError(InvalidArgumentError):
    """The encounter's speech style is not chosen yet (it waits for the first utterance)."""
