"""Exceptions of the reward console.

::

    SpeechBanditError
     +-- InvalidArgumentError (ValueError)
     |    +-- DeviceError           a bad device name or role, an unknown or duplicate device
     |    +-- DeviceFileError       a device file that cannot be read (names the problem)
     +-- Refused                    a request the console turned down (HTTP status + reason)
"""

from __future__ import annotations

from ..errors import InvalidArgumentError, SpeechBanditError

__all__ = ["DeviceError", "DeviceFileError", "Refused"]


class DeviceError(InvalidArgumentError):
    """A device name or role is invalid, or the device is unknown or exists already."""


class DeviceFileError(InvalidArgumentError):
    """The console's device file is malformed; nothing was changed."""


class Refused(SpeechBanditError):
    """A request the console refused: ``status`` is the HTTP status, ``reason`` says why.

    Examples
    --------
    >>> error = Refused(409, "already voted")
    >>> error.status, error.reason, str(error)
    (409, 'already voted', '409: already voted')
    """

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(f"{status}: {reason}")
        self.status = status
        self.reason = reason
