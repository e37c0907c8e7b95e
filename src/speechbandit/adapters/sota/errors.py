"""Exceptions and warnings of the Sota adapter, defined in :mod:`speechbandit.errors`.

All carry ``component="sota"``::

    AdapterError
     +-- UnavailableError          the port cannot be opened, vanished, a write failed, no reply
     +-- ProtocolError             the bridge answered something this driver cannot read
     |    +-- UnsupportedVersionError  the handshake found no common protocol version
     +-- RequestRejectedError      the bridge answered ERR (``.code`` says why)
    ClosedError                    the driver was closed
    InvalidArgumentError           a command was rejected before anything was sent
     +-- UnknownNameError          a gesture the library does not have
    DroppedCommandWarning          on_failure="drop": a command was given up
"""

from __future__ import annotations

from ...errors import DroppedCommandWarning, _renamed

__all__ = ["DroppedCommandWarning"]

__getattr__ = _renamed(
    __name__,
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
)
