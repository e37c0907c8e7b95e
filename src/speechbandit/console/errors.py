"""Exceptions of the reward console, defined in :mod:`speechbandit.errors`.

A bad device name or role is an :class:`~speechbandit.errors.InvalidArgumentError`,
a device file that cannot be read an :class:`~speechbandit.errors.InvalidDataError`,
and a request the console turns down a :class:`~speechbandit.errors.Refused`
(HTTP status + reason).
"""

from __future__ import annotations

from ..errors import Refused, _renamed

__all__ = ["Refused"]

__getattr__ = _renamed(__name__, "DeviceError", "DeviceFileError")
