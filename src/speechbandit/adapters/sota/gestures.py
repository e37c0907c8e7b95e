"""Named gestures as pose sequences, and the word-to-gesture table that picks them from speech.

Gestures are named in the robot's own frame: ``point_left`` turns the robot to
*its* left and points with its left arm. The word table is written in the
listener's frame, the way a guide gives directions ("on your left", "左"), and
:func:`gestures_for` mirrors left and right because a robot that faces its
listener must point to its own right to show the listener's left.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from typing import Final

import attrs

from ...checks import number
from ...errors import InvalidArgumentError
from .axes import AXES, HOME_POSE, check_angles, check_duration
from .protocol import MAX_KEYFRAMES, Frame, encode_keyframe

__all__ = [
    "GESTURES",
    "WORD_GESTURES",
    "Gesture",
    "Keyframe",
    "gestures_for",
    "mirror",
]

_NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")


def _to_items(
    angles: Mapping[str, float] | Iterable[tuple[str, float]],
) -> tuple[tuple[str, float], ...]:
    pairs = dict(angles.items() if isinstance(angles, Mapping) else angles)
    check_angles(pairs)
    return tuple((axis, float(pairs[axis])) for axis in AXES if axis in pairs)


@attrs.define(frozen=True)
class Keyframe:
    """Move the given axes to their angles (degrees) over ``duration_ms``.

    Examples
    --------
    >>> Keyframe(300, {"HEAD_P": 5}).tenths()
    {'HEAD_P': 50}
    >>> Keyframe(300, {"HEAD_P": 9})
    Traceback (most recent call last):
    ...
    speechbandit.errors.InvalidArgumentError: HEAD_P=9 degrees is outside -27..5
    """

    duration_ms: int = attrs.field(converter=check_duration)
    angles: tuple[tuple[str, float], ...] = attrs.field(converter=_to_items)

    def pose(self) -> dict[str, float]:
        """The target angles in degrees."""
        return dict(self.angles)

    def tenths(self) -> dict[str, int]:
        """The target angles in tenths of a degree, as sent."""
        return check_angles(self.pose())


def _check_name(name: object) -> str:
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InvalidArgumentError(
            f"gesture name {name!r} is not a lowercase identifier of at most 32 characters"
        )
    return name


def _check_keyframes(keyframes: Iterable[Keyframe]) -> tuple[Keyframe, ...]:
    frames = tuple(keyframes)
    if not 1 <= len(frames) <= MAX_KEYFRAMES:
        raise InvalidArgumentError(
            f"a gesture needs 1 to {MAX_KEYFRAMES} keyframes, not {len(frames)}"
        )
    if not all(isinstance(k, Keyframe) for k in frames):
        raise InvalidArgumentError("a gesture's keyframes must be Keyframe objects")
    return frames


@attrs.define(frozen=True)
class Gesture:
    """A named sequence of keyframes, played one after the other.

    Examples
    --------
    >>> nod = GESTURES["nod"]
    >>> nod.wire_args()[:2]
    ('nod', '200:HEAD_P=50')
    >>> round(nod.duration_s, 1)
    0.8
    """

    name: str = attrs.field(converter=_check_name)
    keyframes: tuple[Keyframe, ...] = attrs.field(converter=_check_keyframes)

    def __attrs_post_init__(self) -> None:
        # A gesture must fit in one frame, whatever sequence number carries it.
        try:
            Frame(65535, "GESTURE", self.wire_args()).encode()
        except ValueError as exc:
            raise InvalidArgumentError(f"gesture {self.name!r} is too long: {exc}") from exc

    @property
    def duration_s(self) -> float:
        """How long the gesture takes, in seconds."""
        return sum(k.duration_ms for k in self.keyframes) / 1000

    def wire_args(self) -> tuple[str, ...]:
        """The arguments of the ``GESTURE`` command."""
        return (self.name, *(encode_keyframe(k.duration_ms, k.tenths()) for k in self.keyframes))


_MIRRORED_AXIS: Final = {
    "BODY_Y": "BODY_Y",
    "HEAD_Y": "HEAD_Y",
    "HEAD_R": "HEAD_R",
    "HEAD_P": "HEAD_P",
    "L_SHOULDER": "R_SHOULDER",
    "R_SHOULDER": "L_SHOULDER",
    "L_ELBOW": "R_ELBOW",
    "R_ELBOW": "L_ELBOW",
}


def _mirror_name(name: str) -> str:
    if "left" in name:
        return name.replace("left", "right")
    return name.replace("right", "left")


def mirror(gesture: Gesture, name: str | None = None) -> Gesture:
    """The same gesture with the robot's left and right swapped.

    The axis ranges are symmetric under the swap, so a valid gesture mirrors
    to a valid one.

    Examples
    --------
    >>> mirror(GESTURES["point_left"]).name
    'point_right'
    >>> mirror(GESTURES["point_left"]).keyframes[0].pose()["BODY_Y"]
    -45.0
    """
    keyframes = []
    for keyframe in gesture.keyframes:
        pose = {
            _MIRRORED_AXIS[axis]: (value if axis == "HEAD_P" else -value)
            for axis, value in keyframe.angles
        }
        keyframes.append(Keyframe(keyframe.duration_ms, pose))
    return Gesture(name or _mirror_name(gesture.name), keyframes)


def _k(duration_ms: int, **angles: float) -> Keyframe:
    return Keyframe(duration_ms, angles)


_HOME = Keyframe(600, HOME_POSE)

_POINT_LEFT = Gesture(
    "point_left",
    [
        _k(600, BODY_Y=45, HEAD_Y=30, L_SHOULDER=0, L_ELBOW=0),
        _k(800, BODY_Y=45, HEAD_Y=30, L_SHOULDER=0, L_ELBOW=0),
        _HOME,
    ],
)
_LOOK_LEFT = Gesture("look_left", [_k(400, HEAD_Y=60), _k(600, HEAD_Y=60), _k(400, HEAD_Y=0)])

_LIBRARY: list[Gesture] = [
    Gesture("home", [_HOME]),
    _POINT_LEFT,
    mirror(_POINT_LEFT),
    Gesture(
        "point_forward",
        [_k(600, R_SHOULDER=0, R_ELBOW=0, HEAD_P=-5), _k(800, R_SHOULDER=0, R_ELBOW=0), _HOME],
    ),
    Gesture("point_up", [_k(700, R_SHOULDER=150, HEAD_P=-20), _k(800, R_SHOULDER=150), _HOME]),
    Gesture("point_down", [_k(600, R_SHOULDER=45, HEAD_P=5), _k(800, R_SHOULDER=45), _HOME]),
    _LOOK_LEFT,
    mirror(_LOOK_LEFT),
    Gesture("nod", [_k(200, HEAD_P=5), _k(200, HEAD_P=-10), _k(200, HEAD_P=5), _k(200, HEAD_P=0)]),
    Gesture(
        "shake_head",
        [_k(200, HEAD_Y=25), _k(250, HEAD_Y=-25), _k(250, HEAD_Y=25), _k(200, HEAD_Y=0)],
    ),
    Gesture(
        "bow",
        [
            _k(800, HEAD_P=5, L_SHOULDER=-60, R_SHOULDER=60, L_ELBOW=-30, R_ELBOW=30),
            _k(600, HEAD_P=5, L_SHOULDER=-60, R_SHOULDER=60, L_ELBOW=-30, R_ELBOW=30),
            _HOME,
        ],
    ),
    Gesture(
        "wave",
        [
            _k(500, R_SHOULDER=150, R_ELBOW=0, HEAD_R=-10),
            _k(250, R_ELBOW=45),
            _k(250, R_ELBOW=-30),
            _k(250, R_ELBOW=45),
            _k(250, R_ELBOW=-30),
            _HOME,
        ],
    ),
    Gesture(
        "beckon",
        [
            _k(500, R_SHOULDER=20, R_ELBOW=60),
            _k(300, R_ELBOW=0),
            _k(300, R_ELBOW=60),
            _k(300, R_ELBOW=0),
            _HOME,
        ],
    ),
    Gesture(
        "arms_open",
        [
            _k(600, L_SHOULDER=-30, R_SHOULDER=30, L_ELBOW=-60, R_ELBOW=60, HEAD_P=-10),
            _k(700, L_SHOULDER=-30, R_SHOULDER=30, L_ELBOW=-60, R_ELBOW=60),
            _HOME,
        ],
    ),
    Gesture(
        "think",
        [_k(600, HEAD_R=15, HEAD_P=-10, R_SHOULDER=10, R_ELBOW=80), _k(900, HEAD_R=15), _HOME],
    ),
    Gesture("tilt_head", [_k(400, HEAD_R=20), _k(600, HEAD_R=20), _k(400, HEAD_R=0)]),
    Gesture(
        "happy",
        [_k(500, L_SHOULDER=60, R_SHOULDER=-60, HEAD_P=-15), _k(500, HEAD_P=-15), _HOME],
    ),
]

#: The built-in gestures by name.
GESTURES: Final[Mapping[str, Gesture]] = {g.name: g for g in _LIBRARY}

#: (phrase, gesture) pairs, directions in the listener's frame. Latin phrases
#: match whole words, case-insensitively; others (Japanese) match anywhere.
WORD_GESTURES: Final[tuple[tuple[str, str], ...]] = (
    ("on your left", "point_left"),
    ("to your left", "point_left"),
    ("to the left", "point_left"),
    ("turn left", "point_left"),
    ("left", "point_left"),
    ("on your right", "point_right"),
    ("to your right", "point_right"),
    ("to the right", "point_right"),
    ("turn right", "point_right"),
    ("right", "point_right"),
    ("all right", "nod"),
    ("right here", "point_down"),
    ("straight ahead", "point_forward"),
    ("that way", "point_forward"),
    ("over there", "point_forward"),
    ("behind you", "point_forward"),
    ("this way", "beckon"),
    ("upstairs", "point_up"),
    ("downstairs", "point_down"),
    ("hello", "wave"),
    ("goodbye", "wave"),
    ("thank you", "bow"),
    ("sorry", "bow"),
    ("welcome", "arms_open"),
    ("yes", "nod"),
    ("let me see", "think"),
    ("左", "point_left"),
    ("左側", "point_left"),
    ("右", "point_right"),
    ("右側", "point_right"),
    ("まっすぐ", "point_forward"),
    ("あちら", "point_forward"),
    ("そちら", "point_forward"),
    ("後ろ", "point_forward"),
    ("こちら", "beckon"),
    ("上の階", "point_up"),
    ("下の階", "point_down"),
    ("地下", "point_down"),
    ("こんにちは", "wave"),
    ("さようなら", "wave"),
    ("いらっしゃいませ", "arms_open"),
    ("ありがとう", "bow"),
    ("すみません", "bow"),
    ("はい", "nod"),
    ("えーと", "think"),
)


def _pattern(phrase: str) -> re.Pattern[str]:
    words = [re.escape(w) for w in phrase.casefold().split()]
    body = r"\s+".join(words)
    if phrase.isascii():
        return re.compile(rf"(?<![\w']){body}(?![\w'])")
    return re.compile(body)


def _check_table(table: Iterable[tuple[str, str]]) -> list[tuple[str, str]]:
    entries = list(table)
    for entry in entries:
        if (
            not isinstance(entry, tuple)
            or len(entry) != 2
            or not all(isinstance(part, str) and part.strip() for part in entry)
        ):
            raise InvalidArgumentError(
                f"word table entry {entry!r} is not a (phrase, gesture) pair"
            )
    return entries


_LIMIT = number(integer=True, low=1, high=1000, error=InvalidArgumentError)


def gestures_for(
    text: str,
    table: Sequence[tuple[str, str]] = WORD_GESTURES,
    *,
    facing_listener: bool = True,
    limit: int = 3,
) -> list[str]:
    """The gestures the words of ``text`` call for, in the order they are said.

    Overlapping phrases resolve to the longest one starting first ("all right"
    is a nod, not a point to the right); a gesture is not repeated back to
    back; at most ``limit`` gestures are returned.

    Parameters
    ----------
    text
        The utterance.
    table
        (phrase, gesture name) pairs; directions in the listener's frame.
    facing_listener
        Mirror left and right, since the robot faces whoever it guides.
    limit
        The most gestures to return.

    Examples
    --------
    >>> gestures_for("Hello! The shop is on your left, all right?")
    ['wave', 'point_right', 'nod']
    >>> gestures_for("トイレは左側です。", facing_listener=False)
    ['point_left']
    """
    if not isinstance(text, str):
        raise InvalidArgumentError(f"text={text!r} is not a string")
    limit = int(_LIMIT("limit", limit))
    folded = text.casefold()
    matches: list[tuple[int, int, str]] = []
    for phrase, gesture in _check_table(table):
        for found in _pattern(phrase).finditer(folded):
            matches.append((found.start(), -(found.end() - found.start()), gesture))
    matches.sort()
    picked: list[str] = []
    covered_until = 0
    for start, negative_length, gesture in matches:
        if start < covered_until:
            continue
        covered_until = start - negative_length
        if facing_listener:
            gesture = _mirror_name(gesture)
        if picked and picked[-1] == gesture:
            continue
        picked.append(gesture)
        if len(picked) == limit:
            break
    return picked
