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

from .axes import AXES, AXIS_RANGES, HOME_POSE
from .driver import DriverStats, SotaDriver, SotaState
from .emulator import EmulatorStats, RobotState, SotaEmulator
from .errors import (
    SotaArgumentError,
    SotaClosedError,
    SotaCommandError,
    SotaDroppedWarning,
    SotaError,
    SotaLinkError,
    SotaProtocolError,
    SotaTimeoutError,
    SotaVersionError,
    UnknownGestureError,
)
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
    "SotaArgumentError",
    "SotaClosedError",
    "SotaCommandError",
    "SotaDriver",
    "SotaDroppedWarning",
    "SotaEmulator",
    "SotaError",
    "SotaLinkError",
    "SotaProtocolError",
    "SotaState",
    "SotaTimeoutError",
    "SotaVersionError",
    "UnknownGestureError",
    "gestures_for",
    "mirror",
]
