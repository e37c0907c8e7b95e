"""Sota's eight servo axes, their ranges, and the checks every command passes before it is sent.

Angles are given in degrees and travel on the wire in tenths of a degree, so
``HEAD_Y=12.34`` becomes ``HEAD_Y=123``. Signs follow the right-hand rule seen
from the robot: positive ``BODY_Y``/``HEAD_Y`` turn to the robot's left,
negative ``HEAD_P`` lifts the head, arms hang down at ``L_SHOULDER=-90`` and
``R_SHOULDER=90`` and rise towards 0 (forward) and beyond.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

from ...checks import number
from ...errors import InvalidArgumentError

__all__ = [
    "AXES",
    "AXIS_RANGES",
    "HOME_POSE",
    "MAX_DURATION_MS",
    "check_angles",
    "check_color",
    "check_duration",
    "check_level",
    "from_tenths",
]

#: The axes in servo-id order (id 1 is ``BODY_Y``, id 8 is ``HEAD_R``).
AXES: Final = (
    "BODY_Y",
    "L_SHOULDER",
    "L_ELBOW",
    "R_SHOULDER",
    "R_ELBOW",
    "HEAD_Y",
    "HEAD_P",
    "HEAD_R",
)

#: Inclusive (lowest, highest) angle of each axis, in degrees.
AXIS_RANGES: Final[Mapping[str, tuple[int, int]]] = {
    "BODY_Y": (-61, 61),
    "L_SHOULDER": (-180, 60),
    "L_ELBOW": (-90, 65),
    "R_SHOULDER": (-60, 180),
    "R_ELBOW": (-65, 90),
    "HEAD_Y": (-85, 85),
    "HEAD_P": (-27, 5),
    "HEAD_R": (-30, 30),
}

#: Standing straight, arms down, looking ahead (degrees).
HOME_POSE: Final[Mapping[str, float]] = {
    "BODY_Y": 0.0,
    "L_SHOULDER": -90.0,
    "L_ELBOW": 0.0,
    "R_SHOULDER": 90.0,
    "R_ELBOW": 0.0,
    "HEAD_Y": 0.0,
    "HEAD_P": 0.0,
    "HEAD_R": 0.0,
}

#: The longest move one pose command may ask for.
MAX_DURATION_MS: Final = 10_000


_DEGREES = number(error=InvalidArgumentError)
_DURATION = number(integer=True, low=0, high=MAX_DURATION_MS, error=InvalidArgumentError)
_LEVEL = number(integer=True, low=0, high=255, error=InvalidArgumentError)


def check_angles(angles: Mapping[str, object]) -> dict[str, int]:
    """Validate a pose in degrees and return it in tenths of a degree, in servo order.

    Raises
    ------
    InvalidArgumentError
        No axis given, an unknown axis, a value that is not a finite number,
        or an angle outside the axis's range.

    Examples
    --------
    >>> check_angles({"HEAD_Y": 12.34, "BODY_Y": -61})
    {'BODY_Y': -610, 'HEAD_Y': 123}
    >>> check_angles({"HEAD_P": 10})
    Traceback (most recent call last):
    ...
    speechbandit.errors.InvalidArgumentError: HEAD_P=10 degrees is outside -27..5
    """
    if not angles:
        raise InvalidArgumentError(f"a pose needs at least one axis of {', '.join(AXES)}")
    unknown = sorted(set(angles) - set(AXES))
    if unknown:
        raise InvalidArgumentError(
            f"unknown axis {', '.join(map(repr, unknown))}; the axes are {', '.join(AXES)}"
        )
    tenths: dict[str, int] = {}
    for axis in AXES:
        if axis not in angles:
            continue
        value = angles[axis]
        degrees = _DEGREES(axis, value)
        low, high = AXIS_RANGES[axis]
        if not low <= degrees <= high:
            raise InvalidArgumentError(f"{axis}={value!r} degrees is outside {low}..{high}")
        tenths[axis] = round(degrees * 10)
    return tenths


def from_tenths(tenths: Mapping[str, int]) -> dict[str, float]:
    """Tenths of a degree back to degrees.

    Examples
    --------
    >>> from_tenths({"HEAD_Y": 123})
    {'HEAD_Y': 12.3}
    """
    return {axis: value / 10 for axis, value in tenths.items()}


def check_duration(duration_ms: object) -> int:
    """Validate a move's duration: an integer number of milliseconds in 0..MAX_DURATION_MS.

    Examples
    --------
    >>> check_duration(400)
    400
    >>> check_duration(0.5)
    Traceback (most recent call last):
    ...
    speechbandit.errors.InvalidArgumentError: 'duration_ms' must be a whole number \
in [0, 10000], got 0.5
    """
    return int(_DURATION("duration_ms", duration_ms))


def check_level(name: str, value: object) -> int:
    """Validate a brightness or colour channel: an integer in 0..255.

    Examples
    --------
    >>> check_level("mouth", 255)
    255
    """
    return int(_LEVEL(name, value))


def check_color(name: str, color: object) -> tuple[int, int, int]:
    """Validate an (r, g, b) colour, each channel an integer in 0..255.

    Examples
    --------
    >>> check_color("left", (0, 128, 255))
    (0, 128, 255)
    """
    if not isinstance(color, tuple | list) or len(color) != 3:
        raise InvalidArgumentError(f"{name}={color!r} is not an (r, g, b) triple")
    red, green, blue = (check_level(f"{name}[{i}]", c) for i, c in enumerate(color))
    return red, green, blue
