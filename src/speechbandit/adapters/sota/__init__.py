"""Sota, Vstone's social robot, driven over a serial line (extra ``serial``).

:class:`SotaDriver` speaks the protocol of docs/sota-protocol.md to a bridge
program on or beside the robot; :class:`SotaEmulator` is that bridge in Python,
on a pseudo-terminal, so everything runs without a robot.

Examples
--------
>>> from speechbandit.adapters.sota import SotaDriver, SotaEmulator
>>> with SotaEmulator.on_pty() as robot, SotaDriver.open(robot.port) as sota:
...     sota.say_gestures("こんにちは！エレベーターは右側です。")
['wave', 'point_left']
"""

from __future__ import annotations

from ...errors import (
    _renamed,
)
from .axes import AXES, AXIS_RANGES, HOME_POSE
from .driver import DriverStats, SotaDriver, SotaState
from .emulator import EmulatorStats, RobotState, SotaEmulator
from .gestures import GESTURES, WORD_GESTURES, Gesture, Keyframe, gestures_for, mirror
from .protocol import PROTOCOL_VERSION, ErrorCode

__all__ = [
    "AXES",
    "AXIS_RANGES",
    "GESTURES",
    "HOME_POSE",
    "PROTOCOL_VERSION",
    "WORD_GESTURES",
    "DriverStats",
    "EmulatorStats",
    "ErrorCode",
    "Gesture",
    "Keyframe",
    "RobotState",
    "SotaDriver",
    "SotaEmulator",
    "SotaState",
    "gestures_for",
    "mirror",
]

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
