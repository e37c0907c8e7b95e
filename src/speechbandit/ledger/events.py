"""The event log's records: what each event holds, and how it is checked on reading.

Every event is one JSON-ready dict with a format version ``v``, a ``type``,
the ``time`` it was written (seconds since the epoch, UTC) and the ``robot``
that wrote it. The types:

``config``
    The store's first event, and each later change of the learner's options
    or policy: ``format``, ``policy``, ``policy_config``, ``learn_from``,
    ``reward_timeout``, ``timeout_outcome``, ``reason`` and, when the policy
    was created or replaced, ``checkpoint`` (its ``to_dict()``).
``decision``
    ``id``, ``arm``, ``arm_spec``, ``context``, ``propensity``,
    ``propensities``, ``policy``, ``policy_config``, ``posteriors``,
    ``cold_start``, ``learn_from`` and ``checkpoint``: the policy's state
    just after the choice.
``reward``
    ``id``, ``arm``, ``signal``, ``value``, ``source`` and ``learn`` (whether
    the policy was updated with it).
``expiry``
    ``id``, ``arm``, ``outcome`` (``"no_reward"`` or ``"failure"``),
    ``value`` (0.0 for a failure, else null) and ``learn``.
``arm``
    ``action`` (``"add"`` or ``"remove"``), ``arm``, ``arm_spec``,
    ``options`` and ``checkpoint``.

Every event that changes the policy other than by a reward carries a
checkpoint, so the state is the latest checkpoint plus the learning rewards
logged after it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Final

from .errors import CorruptStoreError

__all__ = [
    "ARM",
    "CONFIG",
    "DECISION",
    "EXPIRY",
    "FORMAT",
    "KINDS",
    "REWARD",
    "VERSION",
    "Row",
    "check_event",
    "row_of",
]

FORMAT: Final = "speechbandit.ledger"
VERSION: Final = 1

#: Event type codes in a :data:`Row` (small ints: cheap to make by the million).
DECISION: Final = 0
REWARD: Final = 1
EXPIRY: Final = 2
CONFIG: Final = 3
ARM: Final = 4
KINDS: Final = {
    "decision": DECISION,
    "reward": REWARD,
    "expiry": EXPIRY,
    "config": CONFIG,
    "arm": ARM,
}

#: What the learner needs of an event to rebuild its state, in this order:
#: (seq, kind code, time, decision id, arm (of decisions and learning
#: updates only), signal (a decision's: its ``learn_from``), value, source,
#: learn, outcome, body). ``body`` is the whole event for config and arm
#: events, else None; ``seq`` orders the log (a row id or a byte offset).
Row = tuple[
    int,
    int,
    float,
    str | None,
    str | None,
    str | None,
    float | None,
    str | None,
    bool,
    str | None,
    dict[str, Any] | None,
]

_REQUIRED: Final[dict[str, dict[str, tuple[type, ...]]]] = {
    "config": {
        "format": (str,),
        "policy": (str,),
        "policy_config": (dict,),
        "learn_from": (str,),
        "timeout_outcome": (str,),
    },
    "decision": {
        "id": (str,),
        "arm": (str,),
        "arm_spec": (dict,),
        "context": (dict,),
        "propensity": (float, int),
        "propensities": (dict,),
        "policy": (str,),
        "policy_config": (dict,),
        "posteriors": (dict,),
        "cold_start": (bool,),
        "learn_from": (str,),
    },
    "reward": {
        "id": (str,),
        "arm": (str,),
        "signal": (str,),
        "value": (float, int),
        "learn": (bool,),
    },
    "expiry": {"id": (str,), "arm": (str,), "outcome": (str,), "learn": (bool,)},
    "arm": {"action": (str,), "arm": (str,), "arm_spec": (dict,)},
}


# Exact types: events come from json.loads, whose numbers are int or float
# and never bool unless written as true/false.
_FIELDS: Final = {
    kind: tuple((name, frozenset(types)) for name, types in fields.items())
    for kind, fields in _REQUIRED.items()
}
_NUMBERS: Final = frozenset({float, int})


def check_event(event: object, where: str | tuple[str, int]) -> dict[str, Any]:
    """``event`` if it is a well-formed event of this format version, else CorruptStoreError.

    ``where`` names the record in messages: a string, or (file, line number).
    """
    fields = None
    if type(event) is dict and event.get("v") == VERSION:
        fields = _FIELDS.get(event.get("type"))  # type: ignore[arg-type]
        time = event.get("time")
        if (
            fields is not None
            and type(time) in _NUMBERS
            and math.isfinite(time)  # type: ignore[arg-type]
            and type(event.get("robot")) is str
            and all(type(event.get(name)) in types for name, types in fields)
            and (event["type"] != "config" or event["format"] == FORMAT)
            and type(event.get("checkpoint", {})) is dict
        ):
            return event
    raise CorruptStoreError(f"{_where(where)}: {_problem(event)}")


def _where(where: str | tuple[str, int]) -> str:
    return where if isinstance(where, str) else f"{where[0]}:{where[1]}"


def _problem(event: object) -> str:
    """What is wrong with an event that failed :func:`check_event`."""
    if not isinstance(event, dict):
        return f"an event must be a JSON object, got {event!r:.80}"
    version = event.get("v")
    if version != VERSION:
        return f"event format version {version!r}; this speechbandit reads version {VERSION}"
    kind = event.get("type")
    fields = _FIELDS.get(kind) if isinstance(kind, str) else None
    if fields is None:
        return f"unknown event type {kind!r}"
    time = event.get("time")
    if not isinstance(time, (int, float)) or isinstance(time, bool) or not math.isfinite(time):
        return f"{kind} event without a valid 'time': {time!r}"
    if type(event.get("robot")) is not str:
        return f"{kind} event without a 'robot' id"
    for name, types in fields:
        if type(event.get(name)) not in types:
            return f"{kind} event has a malformed {name!r}: {event.get(name)!r:.80}"
    if kind == "config" and event["format"] != FORMAT:
        return f"not a speechbandit ledger (format {event['format']!r})"
    return "malformed checkpoint"


def row_of(seq: int, event: Mapping[str, Any]) -> Row:
    """The :data:`Row` of a checked event."""
    kind = KINDS[event["type"]]
    value = event.get("value")
    learn = bool(event.get("learn", False))
    return (
        seq,
        kind,
        float(event["time"]),
        event.get("id"),
        event["arm"] if kind == DECISION or learn else None,
        event["learn_from"] if kind == DECISION else event.get("signal"),
        None if value is None else float(value),
        event.get("source"),
        learn,
        event.get("outcome"),
        dict(event) if kind >= CONFIG else None,
    )
