"""Exceptions raised by speechbandit.

Every error about bad input is a :class:`ValueError` subclass, so callers that
already guard numeric code with ``except ValueError`` keep working, and every
error speechbandit raises is a :class:`SpeechBanditError`.
"""

from __future__ import annotations

__all__ = [
    "AdapterError",
    "InvalidArgumentError",
    "InvalidRewardError",
    "MissingExtraError",
    "SpeechBanditError",
    "StateFormatError",
    "UnknownArmError",
]


class SpeechBanditError(Exception):
    """Base class of every exception raised by speechbandit."""


class InvalidArgumentError(SpeechBanditError, ValueError):
    """A public call was given a value it cannot accept; nothing was changed."""


class UnknownArmError(InvalidArgumentError):
    """An arm, or an arm name, is not one of the policy's arms."""


class InvalidRewardError(InvalidArgumentError):
    """A reward is not a finite number in [0, 1]."""


class StateFormatError(InvalidArgumentError):
    """A serialised policy (``to_dict`` output) is malformed or of an unknown version."""


class MissingExtraError(SpeechBanditError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class AdapterError(SpeechBanditError):
    """A robot, speech or language backend failed; adapters raise subclasses of this."""
