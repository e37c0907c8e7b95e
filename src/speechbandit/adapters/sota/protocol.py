"""The host-to-bridge wire protocol, version 1 (specified in docs/sota-protocol.md).

One frame is one line of printable ASCII::

    $<seq> <VERB> <arg> <arg> ...*<crc32>\\n

``seq`` is a decimal sequence number in 0..65535 chosen by the host, ``crc32``
eight hex digits of :func:`zlib.crc32` over the text between ``$`` and ``*``
(Java: ``java.util.zip.CRC32``). A receiver resynchronises after garbage by
reading up to the next newline and keeping only what follows the last ``$``;
a line whose CRC does not match is dropped, and the host resends.

The bridge answers every request with the request's ``seq`` and either ``OK``
(optionally followed by ``KEY=value`` fields) or ``ERR <code> <message>``.
"""

from __future__ import annotations

import enum
import re
import zlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Final

import attrs

from ...errors import InvalidArgumentError, RequestRejectedError, _renamed
from .axes import AXES, AXIS_RANGES, MAX_DURATION_MS

__all__ = [
    "MAX_FRAME_BYTES",
    "MAX_KEYFRAMES",
    "MAX_SEQ",
    "PROTOCOL_VERSION",
    "ErrorCode",
    "Frame",
    "FrameDecoder",
    "wire_error",
    "check_gesture_name",
    "check_sound_name",
    "crc32",
    "encode_color",
    "encode_keyframe",
    "encode_pose",
    "parse_color",
    "parse_fields",
    "parse_keyframe",
    "parse_pose",
]

#: The protocol version this module speaks; the handshake (``HELLO``) checks it.
PROTOCOL_VERSION: Final = 1
#: The longest frame, from ``$`` to the newline inclusive.
MAX_FRAME_BYTES: Final = 1024
#: The most keyframes one gesture may have.
MAX_KEYFRAMES: Final = 16
#: Sequence numbers wrap around after this one.
MAX_SEQ: Final = 65535

_START: Final = b"$"
_CRC_MARK: Final = b"*"
_SEQ = re.compile(r"0|[1-9][0-9]{0,4}")
_VERB = re.compile(r"[A-Z]{1,16}")
_TOKEN = re.compile(r"[!-~]+")  # printable ASCII without space; $ and * excluded below
_CRC = re.compile(rb"[0-9a-f]{8}")
_GESTURE_NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")
_SOUND_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_./-]{0,63}")


class ErrorCode(enum.IntEnum):
    """The codes after ``ERR`` in a bridge's reply."""

    #: The frame's CRC matched but its arguments do not parse.
    MALFORMED = 1
    #: The verb is not one of this protocol version's commands.
    UNKNOWN_COMMAND = 2
    #: An angle, duration, colour or level is outside its range.
    OUT_OF_RANGE = 3
    #: ``HELLO`` offered a protocol version the bridge does not speak.
    VERSION = 4
    #: A command other than ``HELLO`` came before the handshake.
    NOT_READY = 5
    #: The robot cannot take the command now (e.g. servos still initialising).
    BUSY = 6
    #: A servo, LED or the speaker reported a fault.
    HARDWARE = 7
    #: ``PLAY`` named a sound the robot does not have.
    NOT_FOUND = 8


def wire_error(code: ErrorCode, message: str) -> RequestRejectedError:
    """The error of a request the bridge must answer with ``ERR code message``."""
    return RequestRejectedError(message, component="sota-bridge", code=code)


def crc32(body: bytes) -> int:
    """CRC-32 (IEEE 802.3, as zlib and java.util.zip.CRC32 compute it).

    Examples
    --------
    >>> f"{crc32(b'123456789'):08x}"
    'cbf43926'
    """
    return zlib.crc32(body) & 0xFFFFFFFF


def _clean(word: str) -> str:
    """A message word with every character the framing reserves replaced by '?'."""
    return "".join(c if "!" <= c <= "~" and c not in "$*" else "?" for c in word)


def _to_args(args: Iterable[str]) -> tuple[str, ...]:
    return tuple(args)


@attrs.define(frozen=True)
class Frame:
    """One request or reply: sequence number, verb, arguments.

    Examples
    --------
    >>> frame = Frame(7, "PING")
    >>> frame.encode()
    b'$7 PING*5b78b6e7\\n'
    >>> FrameDecoder().feed(b"noise$$7 PING*5b78b6e7\\r\\n")
    [Frame(seq=7, verb='PING', args=())]
    """

    seq: int = attrs.field()
    verb: str = attrs.field()
    args: tuple[str, ...] = attrs.field(default=(), converter=_to_args)

    @seq.validator
    def _check_seq(self, _: object, value: int) -> None:
        if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value <= MAX_SEQ:
            raise InvalidArgumentError(f"seq={value!r} is not an integer in 0..{MAX_SEQ}")

    @verb.validator
    def _check_verb(self, _: object, value: str) -> None:
        if not isinstance(value, str) or not _VERB.fullmatch(value):
            raise InvalidArgumentError(f"verb={value!r} is not 1 to 16 capital letters")

    @args.validator
    def _check_args(self, _: object, value: tuple[str, ...]) -> None:
        for arg in value:
            if not isinstance(arg, str) or not _TOKEN.fullmatch(arg) or "$" in arg or "*" in arg:
                raise InvalidArgumentError(
                    f"argument {arg!r} is empty or has a space, '$', '*' or non-ASCII"
                )

    @property
    def body(self) -> bytes:
        """The bytes the CRC covers."""
        return " ".join((str(self.seq), self.verb, *self.args)).encode("ascii")

    @property
    def is_reply(self) -> bool:
        """Whether this is a bridge's answer (``OK`` or ``ERR``)."""
        return self.verb in ("OK", "ERR")

    def encode(self) -> bytes:
        """The frame on the wire, newline included."""
        body = self.body
        data = b"$" + body + b"*" + f"{crc32(body):08x}".encode("ascii") + b"\n"
        if len(data) > MAX_FRAME_BYTES:
            raise InvalidArgumentError(f"a frame of {len(data)} bytes exceeds {MAX_FRAME_BYTES}")
        return data

    @classmethod
    def ok(cls, seq: int, fields: Mapping[str, object] | None = None) -> Frame:
        """An ``OK`` reply with ``KEY=value`` fields."""
        return cls(seq, "OK", tuple(f"{k}={v}" for k, v in (fields or {}).items()))

    @classmethod
    def err(cls, seq: int, code: ErrorCode, message: str) -> Frame:
        """An ``ERR code message`` reply; the message's reserved characters become '?'."""
        words = [_clean(w) for w in message.split()] or ["error"]
        return cls(seq, "ERR", (str(int(code)), *words))

    def error(self) -> tuple[int, str]:
        """The (code, message) of an ``ERR`` reply."""
        if self.verb != "ERR" or not self.args or not self.args[0].isdigit():
            raise InvalidArgumentError(f"{self.encode()!r} is not an ERR reply with a numeric code")
        return int(self.args[0]), " ".join(self.args[1:])


def _parse_line(line: bytes) -> Frame | str:
    """A frame from one line (without newline), or the reason it is rejected."""
    start = line.rfind(_START)
    if start < 0:
        return "no '$' on the line"
    candidate = line[start + 1 :]
    mark = candidate.rfind(_CRC_MARK)
    if mark < 0:
        return "no '*' before the CRC"
    body, crc_text = candidate[:mark], candidate[mark + 1 :]
    if not _CRC.fullmatch(crc_text):
        return "the CRC is not 8 lowercase hex digits"
    if int(crc_text, 16) != crc32(body):
        return "CRC mismatch"
    try:
        text = body.decode("ascii")
    except UnicodeDecodeError:
        return "non-ASCII bytes in the frame"
    parts = text.split(" ")
    if len(parts) < 2 or not _SEQ.fullmatch(parts[0]) or int(parts[0]) > MAX_SEQ:
        return "no sequence number in 0..65535"
    try:
        return Frame(int(parts[0]), parts[1], tuple(parts[2:]))
    except ValueError as exc:
        return str(exc)


class FrameDecoder:
    """Turns a byte stream into frames, skipping garbage and frames with a bad CRC.

    ``rejected`` counts dropped lines and ``last_rejection`` says why the last
    one was dropped.

    Examples
    --------
    >>> decoder = FrameDecoder()
    >>> decoder.feed(b"\\x00\\xffgarbage\\n$3 PI")
    []
    >>> decoder.feed(b"NG*00000000\\n" + Frame(4, "PING").encode())
    [Frame(seq=4, verb='PING', args=())]
    >>> decoder.rejected, decoder.last_rejection
    (2, 'CRC mismatch')
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self.rejected = 0
        self.last_rejection: str | None = None

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.last_rejection = reason

    def feed(self, data: bytes) -> list[Frame]:
        """Add received bytes; return the complete frames they finish, in order."""
        self._buffer += data
        frames: list[Frame] = []
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                break
            line = bytes(self._buffer[:end]).rstrip(b"\r")
            del self._buffer[: end + 1]
            if not line:
                continue
            parsed = _parse_line(line)
            if isinstance(parsed, Frame):
                frames.append(parsed)
            else:
                self._reject(parsed)
        if len(self._buffer) > MAX_FRAME_BYTES:
            # A line this long is noise; keep only a frame that may be starting.
            start = self._buffer.rfind(_START)
            keep = self._buffer[start:] if start >= 0 else b""
            if len(keep) > MAX_FRAME_BYTES:
                keep = b""
            self._buffer = bytearray(keep)
            self._reject("line longer than the frame limit")
        return frames


def parse_fields(args: Iterable[str]) -> dict[str, str]:
    """``KEY=value`` arguments of an ``OK`` reply as a dict.

    Examples
    --------
    >>> parse_fields(["PROTO=1", "BRIDGE=sota-emulator/0.1.0"])
    {'PROTO': '1', 'BRIDGE': 'sota-emulator/0.1.0'}
    """
    fields: dict[str, str] = {}
    for arg in args:
        key, sep, value = arg.partition("=")
        if not sep or not key:
            raise InvalidArgumentError(f"reply field {arg!r} is not KEY=value")
        fields[key] = value
    return fields


def _int(text: str, what: str) -> int:
    if not re.fullmatch(r"-?[0-9]{1,6}", text):
        raise wire_error(ErrorCode.MALFORMED, f"{what} {text!r} is not an integer")
    return int(text)


def encode_pose(duration_ms: int, tenths: Mapping[str, int]) -> tuple[str, ...]:
    """``POSE`` arguments: the duration, then ``AXIS=tenths`` in servo order.

    Examples
    --------
    >>> encode_pose(500, {"HEAD_Y": 300, "BODY_Y": -100})
    ('500', 'BODY_Y=-100', 'HEAD_Y=300')
    """
    return (str(duration_ms), *(f"{a}={tenths[a]}" for a in AXES if a in tenths))


def parse_pose(args: Sequence[str]) -> tuple[int, dict[str, int]]:
    """The bridge's check of ``POSE`` arguments: (duration, tenths per axis).

    Raises
    ------
    RequestRejectedError
        MALFORMED for bad syntax, an unknown or repeated axis; OUT_OF_RANGE
        for a duration or angle outside its range.
    """
    if len(args) < 2:
        raise wire_error(ErrorCode.MALFORMED, "POSE needs a duration and at least one AXIS=tenths")
    duration = _int(args[0], "duration")
    if not 0 <= duration <= MAX_DURATION_MS:
        raise wire_error(ErrorCode.OUT_OF_RANGE, f"duration {duration} ms is outside 0..10000")
    return duration, _parse_angles(args[1:])


def _parse_angles(items: Iterable[str]) -> dict[str, int]:
    tenths: dict[str, int] = {}
    for item in items:
        axis, sep, value = item.partition("=")
        if not sep or axis not in AXIS_RANGES:
            raise wire_error(ErrorCode.MALFORMED, f"{item!r} is not AXIS=tenths of a known axis")
        if axis in tenths:
            raise wire_error(ErrorCode.MALFORMED, f"axis {axis} given twice")
        angle = _int(value, axis)
        low, high = AXIS_RANGES[axis]
        if not low * 10 <= angle <= high * 10:
            raise wire_error(
                ErrorCode.OUT_OF_RANGE, f"{axis}={angle} tenths is outside {low * 10}..{high * 10}"
            )
        tenths[axis] = angle
    return tenths


def encode_keyframe(duration_ms: int, tenths: Mapping[str, int]) -> str:
    """One ``GESTURE`` keyframe: ``<ms>:AXIS=tenths,AXIS=tenths``.

    Examples
    --------
    >>> encode_keyframe(300, {"HEAD_P": 50})
    '300:HEAD_P=50'
    """
    return f"{duration_ms}:" + ",".join(f"{a}={tenths[a]}" for a in AXES if a in tenths)


def parse_keyframe(token: str) -> tuple[int, dict[str, int]]:
    """The bridge's check of one ``GESTURE`` keyframe (see :func:`parse_pose`)."""
    duration_text, sep, angles = token.partition(":")
    if not sep or not angles:
        raise wire_error(ErrorCode.MALFORMED, f"keyframe {token!r} is not <ms>:AXIS=tenths,...")
    return parse_pose([duration_text, *angles.split(",")])


def check_gesture_name(name: str) -> None:
    """Reject (``wire_error``) a ``name`` not a lowercase identifier of up to 32 characters."""
    if not _GESTURE_NAME.fullmatch(name):
        raise wire_error(
            ErrorCode.MALFORMED, f"gesture name {name!r} is not [a-z][a-z0-9_]{{0,31}}"
        )


def check_sound_name(name: str) -> None:
    """Reject (``wire_error``) a ``name`` that is not a safe sound file name on the robot."""
    if not _SOUND_NAME.fullmatch(name) or ".." in name:
        raise wire_error(
            ErrorCode.MALFORMED, f"sound name {name!r} is not 1-64 of A-Za-z0-9_./- without '..'"
        )


def encode_color(color: tuple[int, int, int]) -> str:
    """``r,g,b``.

    Examples
    --------
    >>> encode_color((255, 0, 16))
    '255,0,16'
    """
    return ",".join(str(c) for c in color)


def parse_color(text: str) -> tuple[int, int, int]:
    """The bridge's check of an ``r,g,b`` colour."""
    parts = text.split(",")
    if len(parts) != 3:
        raise wire_error(ErrorCode.MALFORMED, f"colour {text!r} is not r,g,b")
    red, green, blue = (_int(p, "colour channel") for p in parts)
    for channel in (red, green, blue):
        if not 0 <= channel <= 255:
            raise wire_error(ErrorCode.OUT_OF_RANGE, f"colour channel {channel} is outside 0..255")
    return red, green, blue


__getattr__ = _renamed(__name__, "WireError")
