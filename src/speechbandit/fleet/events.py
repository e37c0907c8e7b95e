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

``(robot, seq)`` is the event's identity: every robot applies each identity
at most once, so a re-sent entry is harmless. An entry that does not read
back as a :class:`FleetEvent` of the fleet's arms is refused by
:func:`decode` with :class:`InvalidDataError` and never reaches a posterior.
"""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping
from typing import Any, Final, Literal

import attrs

from ..errors import InvalidDataError, _renamed

__all__ = ["MAX_ENTRY_BYTES", "FleetEvent", "decode", "encode"]

ENTRY_VERSION: Final = "1"
#: An entry larger than this is refused (a hostile or broken publisher).
MAX_ENTRY_BYTES: Final = 8192
_MAX_ROBOT_ID: Final = 128
_FIELDS: Final = frozenset({"v", "robot", "seq", "kind", "arm", "value", "time", "ctx"})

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


def encode(event: FleetEvent) -> dict[str, str]:
    """The stream fields of ``event``."""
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
    return fields


def decode(fields: Mapping[Any, Any], arms: Collection[str]) -> FleetEvent:
    """Read one stream entry strictly; :class:`InvalidDataError` says what is wrong."""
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
        raise InvalidDataError(f"entry format {text.get('v')!r}, expected {ENTRY_VERSION!r}")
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
    if not text.isdigit() or len(text) > 18 or int(text) < 1:
        raise InvalidDataError(f"seq must be a whole number >= 1, got {text[:40]!r}")
    return int(text)


def _finite(text: str, field: str) -> float:
    try:
        number = float(text)
    except ValueError:
        raise InvalidDataError(f"{field} must be a number, got {text[:40]!r}") from None
    if not math.isfinite(number):
        raise InvalidDataError(f"{field} must be finite, got {text[:40]!r}")
    return number


def _context(text: str) -> dict[str, Any]:
    def refuse(constant: str) -> Any:
        raise InvalidDataError(f"ctx holds {constant}, not a finite number")

    try:
        value = json.loads(text, parse_constant=refuse)
    except (ValueError, RecursionError):
        raise InvalidDataError("ctx is not valid JSON") from None
    if not isinstance(value, dict):
        raise InvalidDataError("ctx must be a JSON object")
    return value


__getattr__ = _renamed(__name__, "FleetEventError")
