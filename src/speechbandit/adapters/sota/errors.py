"""Exceptions and warnings of the Sota adapter.

::

    AdapterError
     └── SotaError
          ├── SotaLinkError          the port cannot be opened, vanished, or a write failed
          │    ├── SotaTimeoutError  no reply after every resend
          │    └── SotaClosedError   used after close (also a ClosedError)
          ├── SotaProtocolError      the bridge answered something this driver cannot read
          │    └── SotaVersionError  the handshake found no common protocol version
          └── SotaCommandError       the bridge answered ERR (``.code`` says why)
    InvalidArgumentError (a ValueError)
     └── SotaArgumentError           a command was rejected before anything was sent
          └── UnknownGestureError
    RuntimeWarning
     └── SotaDroppedWarning          on_failure="drop": a command was given up
"""

from __future__ import annotations

from ...errors import AdapterError, ClosedError, InvalidArgumentError

__all__ = [
    "SotaArgumentError",
    "SotaClosedError",
    "SotaCommandError",
    "SotaDroppedWarning",
    "SotaError",
    "SotaLinkError",
    "SotaProtocolError",
    "SotaTimeoutError",
    "SotaVersionError",
    "UnknownGestureError",
]


class SotaError(AdapterError):
    """The robot, its bridge or the serial line failed."""


class SotaLinkError(SotaError):
    """The serial port cannot be opened, has vanished, or a write to it failed."""


class SotaClosedError(SotaLinkError, ClosedError):
    """The driver was used after :meth:`~speechbandit.adapters.sota.SotaDriver.close`."""


class SotaTimeoutError(SotaLinkError):
    """The bridge did not answer a command, nor any of its resends."""


class SotaProtocolError(SotaError):
    """The bridge sent a reply that does not follow docs/sota-protocol.md."""


class SotaVersionError(SotaProtocolError):
    """The version handshake found no protocol version both sides speak."""


class SotaCommandError(SotaError):
    """The bridge refused a command with ``ERR``; ``code`` is its :class:`ErrorCode`."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(f"the bridge refused the command: {message} (error {code})")
        self.code = code
        self.detail = message


class SotaArgumentError(InvalidArgumentError):
    """A Sota command has an unknown axis, an angle out of range, NaN, or a bad duration."""


class UnknownGestureError(SotaArgumentError):
    """A gesture name is not in the driver's gesture library."""


class SotaDroppedWarning(RuntimeWarning):
    """A command was dropped because the robot failed and ``on_failure="drop"``."""
