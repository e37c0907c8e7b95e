"""What robots put on the fleet stream, and the strict reading of it.

A stream entry is a flat mapping of short fields (Redis Streams store field
and value strings)::

    v      1                    the entry format
    robot  "sota-2"             who decided or was rewarded
    seq    "17"                 that robot's own counter, from 1, one per event
    kind   "decision" | "reward"
    arm    "ND"
    value  "1.0"                the reward in [0, 1] (a decision has none)
    time   "1765765000.25"      seconds since the epoch (when it happened)
    ctx    "{...}"              the decision's context as JSON (may be "{}")
    mac    "9f2c..."            HMAC-SHA256 of the other fields (when the fleet has a key)

``(robot, seq)`` is the event's identity: every robot applies each identity
at most once, so a re-sent entry is harmless. An entry that does not read
back as a :class:`FleetEvent` of the fleet's arms is refused by
:func:`decode` with :class:`InvalidDataError` and never reaches a posterior.
The reading is strict, field by field: ``seq`` is ASCII digits without a
sign, underscores or leading zeros; numbers are plain decimals (``0_1``,
``1e400``, ``nan`` and ``inf`` are refused); ``time`` is not negative (and,
for a reader that gives its clock, within :data:`FUTURE_SECONDS` ahead and
:data:`PAST_SECONDS` behind it); a context is a JSON object of at most
:data:`MAX_CONTEXT_KEYS` keys, nested at most :data:`MAX_CONTEXT_DEPTH`
deep, whose numbers are finite and at most :data:`MAX_CONTEXT_NUMBER` in
size. With a fleet key (:func:`sign`), an entry whose ``mac`` does not match
its fields is refused too, so only holders of the key can speak for a robot.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import re
from collections.abc import Collection, Mapping
from typing import Any, Final, Literal

import attrs

from ..errors import InvalidDataError, _renamed

__all__ = [
    "MAX_ENTRY_BYTES",
    "FleetEvent",
    "check_context",
    "decode",
    "encode",
    "sign",
]

ENTRY_VERSION: Final = "1"
#: An entry larger than this is refused (a hostile or broken publisher).
MAX_ENTRY_BYTES: Final = 8192
_MAX_ROBOT_ID: Final = 128
_FIELDS: Final = frozenset({"v", "robot", "seq", "kind", "arm", "value", "time", "ctx", "mac"})
#: How far ahead of the reader's clock an entry's time may be (clock skew).
FUTURE_SECONDS: Final = 300.0
#: How far behind the reader's clock an entry's time may be (a robot cut off for long).
PAST_SECONDS: Final = 366 * 86400.0
MAX_CONTEXT_KEYS: Final = 64
MAX_CONTEXT_DEPTH: Final = 4
MAX_CONTEXT_NUMBER: Final = 1e12
_MAX_CONTEXT_TEXT: Final = 256
_SEQ: Final = re.compile(r"[1-9][0-9]{0,17}")
_DECIMAL: Final = re.compile(r"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]{1,3})?")
_MAC: Final = re.compile(r"[0-9a-f]{64}")

Kind = Literal["decision", "reward"]


@attrs.frozen
class FleetEvent:
    """One robot's decision or reward, as the fleet shares it."""

    robot: str
    seq: int
    kind: Kind
    arm: str
    time: float
    value: float | None = None
    context: Mapping[str, Any] = attrs.field(factory=dict)

    @property
    def key(self) -> tuple[str, int]:
        """The event's identity across the fleet."""
        return (self.robot, self.seq)


def encode(event: FleetEvent, key: bytes | None = None, fleet: str = "") -> dict[str, str]:
    """The stream fields of ``event``, signed with the fleet's ``key`` if there is one."""
    fields = {
        "v": ENTRY_VERSION,
        "robot": event.robot,
        "seq": str(event.seq),
        "kind": event.kind,
        "arm": event.arm,
        "time": repr(float(event.time)),
        "ctx": json.dumps(dict(event.context), separators=(",", ":"), sort_keys=True),
    }
    if event.value is not None:
        fields["value"] = repr(float(event.value))
    if key is not None:
        fields["mac"] = sign(fields, key, fleet)
    return fields


def sign(fields: Mapping[str, str], key: bytes, fleet: str) -> str:
    """The HMAC-SHA256 (hex) of an entry's fields other than ``mac``, bound to the fleet's name."""
    message = json.dumps(
        [fleet, sorted((k, v) for k, v in fields.items() if k != "mac")],
        separators=(",", ":"),
        ensure_ascii=True,
    )
    return hmac.new(key, message.encode("ascii"), hashlib.sha256).hexdigest()


def check_context(context: object) -> dict[str, Any]:
    """``context`` as a fleet entry may carry it, or :class:`InvalidDataError` saying why not."""
    if not isinstance(context, Mapping):
        raise InvalidDataError("a context must be a mapping")
    text = json.dumps(dict(context), separators=(",", ":"), sort_keys=True, allow_nan=False)
    return _context(text)


def decode(
    fields: Mapping[Any, Any],
    arms: Collection[str],
    *,
    now: float | None = None,
    key: bytes | None = None,
    fleet: str = "",
) -> FleetEvent:
    """Read one stream entry strictly; :class:`InvalidDataError` says what is wrong.

    ``now`` (the reader's clock) bounds the entry's time; ``key`` (the
    fleet's) requires a matching ``mac``.
    """
    if not isinstance(fields, Mapping):
        raise InvalidDataError(f"an entry must be a mapping of fields, got {type(fields).__name__}")
    text = {_text(k, "field name"): _text(v, f"field {k!r}") for k, v in fields.items()}
    size = sum(len(k) + len(v) for k, v in text.items())
    if size > MAX_ENTRY_BYTES:
        raise InvalidDataError(f"entry of {size} bytes is larger than {MAX_ENTRY_BYTES}")
    unknown = set(text) - _FIELDS
    if unknown:
        raise InvalidDataError(f"unknown fields {sorted(unknown)}")
    if text.get("v") != ENTRY_VERSION:
        raise InvalidDataError(f"entry format {text.get('v')!r:.40}, expected {ENTRY_VERSION!r}")
    if key is not None:
        mac = text.get("mac", "")
        if not _MAC.fullmatch(mac) or not hmac.compare_digest(mac, sign(text, key, fleet)):
            raise InvalidDataError(
                "the entry's mac does not match the fleet key (forged or altered)"
            )
    robot = _required(text, "robot")
    if len(robot) > _MAX_ROBOT_ID or not robot.isprintable() or not robot.strip():
        raise InvalidDataError(f"bad robot id {robot[:40]!r}")
    seq = _whole(_required(text, "seq"))
    kind = _required(text, "kind")
    if kind not in ("decision", "reward"):
        raise InvalidDataError(f"kind must be 'decision' or 'reward', got {kind[:40]!r}")
    arm = _required(text, "arm")
    if arm not in arms:
        raise InvalidDataError(f"arm {arm[:40]!r} is not one of this fleet's arms")
    time = _finite(_required(text, "time"), "time")
    if time < 0:
        raise InvalidDataError(f"time must not be negative, got {text['time'][:40]!r}")
    if now is not None and not now - PAST_SECONDS <= time <= now + FUTURE_SECONDS:
        raise InvalidDataError(
            f"time {time:.6g} is outside the window of this robot's clock ({now:.6g} - "
            f"{PAST_SECONDS:.0f} s to + {FUTURE_SECONDS:.0f} s)"
        )
    value: float | None = None
    if kind == "reward":
        value = _finite(_required(text, "value"), "value")
        if not 0.0 <= value <= 1.0:
            raise InvalidDataError(f"a reward must be in [0, 1], got {value!r}")
    elif "value" in text:
        raise InvalidDataError("a decision carries no value")
    context = _context(text.get("ctx", "{}"))
    return FleetEvent(robot, seq, kind, arm, time, value, context)  # type: ignore[arg-type]


def _text(value: object, what: str) -> str:
    if isinstance(value, bytes):
        try:
            return value.decode("utf-8")
        except UnicodeDecodeError:
            raise InvalidDataError(f"{what} is not UTF-8") from None
    if not isinstance(value, str):
        raise InvalidDataError(f"{what} must be text, got {type(value).__name__}")
    return value


def _required(text: Mapping[str, str], field: str) -> str:
    value = text.get(field)
    if value is None:
        raise InvalidDataError(f"entry lacks the field {field!r}")
    return value


def _whole(text: str) -> int:
    if not _SEQ.fullmatch(text):
        raise InvalidDataError(
            f"seq must be a whole number >= 1 in ASCII digits, got {text[:40]!r}"
        )
    return int(text)


def _finite(text: str, field: str) -> float:
    if not _DECIMAL.fullmatch(text):
        raise InvalidDataError(f"{field} must be a plain decimal number, got {text[:40]!r}")
    number = float(text)
    if not math.isfinite(number):
        raise InvalidDataError(f"{field} must be finite, got {text[:40]!r}")
    return number


class _Refused(Exception):
    """A context value outside the bounds (raised from inside the JSON parser)."""


def _refuse(constant: str) -> Any:
    raise _Refused(f"ctx holds {constant}, not a finite number")


def _bounded_float(text: str) -> float:
    number = float(text)
    if not math.isfinite(number) or abs(number) > MAX_CONTEXT_NUMBER:
        raise _Refused(f"ctx holds {text[:40]}, beyond +-{MAX_CONTEXT_NUMBER:g}")
    return number


def _bounded_int(text: str) -> int:
    if len(text) > 13 or abs(int(text)) > MAX_CONTEXT_NUMBER:
        raise _Refused(f"ctx holds {text[:40]}, beyond +-{MAX_CONTEXT_NUMBER:g}")
    return int(text)


def _context(text: str) -> dict[str, Any]:
    try:
        value = json.loads(
            text, parse_constant=_refuse, parse_float=_bounded_float, parse_int=_bounded_int
        )
    except _Refused as exc:
        raise InvalidDataError(str(exc)) from None
    except (ValueError, RecursionError):
        raise InvalidDataError("ctx is not valid JSON") from None
    if not isinstance(value, dict):
        raise InvalidDataError("ctx must be a JSON object")
    keys = 0
    stack: list[tuple[object, int]] = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            keys += len(item)
            children: list[object] = list(item.values())
        elif isinstance(item, list):
            children = list(item)
        else:
            if isinstance(item, str) and len(item) > _MAX_CONTEXT_TEXT:
                raise InvalidDataError(f"ctx holds a text longer than {_MAX_CONTEXT_TEXT}")
            continue
        if depth > MAX_CONTEXT_DEPTH:
            raise InvalidDataError(f"ctx is nested deeper than {MAX_CONTEXT_DEPTH}")
        if keys > MAX_CONTEXT_KEYS:
            raise InvalidDataError(f"ctx holds more than {MAX_CONTEXT_KEYS} keys")
        stack.extend((child, depth + 1) for child in children)
    return value


__getattr__ = _renamed(__name__, "FleetEventError")
