"""The event log's records: how each event is built, written, read back and checked.

Every event is one JSON-ready dict with a format version ``v``, a ``type``,
the ``time`` it was written (seconds since the epoch, UTC) and the ``robot``
that wrote it. The types, each made by its builder here (the learner builds
no event itself):

``config`` (:func:`config_event`)
    The store's first event, and each later change of the learner's options
    or policy: ``format``, ``policy``, ``policy_config``, ``learn_from``,
    ``reward_timeout``, ``timeout_outcome``, ``reason`` and, when the policy
    was created or replaced, ``checkpoint`` (its ``to_dict()``).
``decision`` (:func:`decision_event`)
    ``id``, ``arm``, ``arm_spec``, ``context``, ``propensity``,
    ``propensities``, ``policy``, ``policy_config``, ``posteriors``,
    ``cold_start``, ``allowed`` (the arm names the choice was restricted to,
    or null), ``learn_from`` and, on every ``CHECKPOINT_EVERY``-th decision,
    ``checkpoint``: the policy's state just after the choice.
``reward`` (:func:`reward_event`)
    ``id``, ``arm``, ``signal``, ``value``, ``source`` and ``learn`` (whether
    the policy was updated with it).
``expiry`` (:func:`expiry_event`)
    ``id``, ``arm``, ``outcome`` (``"no_reward"`` or ``"failure"``),
    ``value`` (0.0 for a failure, else null) and ``learn``.
``arm`` (:func:`arm_event`)
    ``action`` (``"add"`` or ``"remove"``), ``arm``, ``arm_spec``,
    ``options`` and ``checkpoint``.
``fleet`` (:func:`fleet_event`)
    ``batches``: what a fleet robot applied from the fleet stream since its
    previous event, in order (see :mod:`speechbandit.fleet.policy`); replayed
    in place, so a fleet robot's checkpoints follow the usual cadence.

Config and arm events carry a checkpoint, and so does every
``CHECKPOINT_EVERY``-th decision, so the state is the latest checkpoint plus
what was logged after it: each later decision's choice replayed (the same
calls, checked to give the logged arm) and each learning reward applied, in
log order. Events read back are checked as strictly as the learner
checks what it is given (:func:`check_event`, and the log as a whole in
:func:`speechbandit.ledger.snapshot.snapshot_from_rows`).

On disk every record carries a CRC-32 of its bytes, so a flipped byte is a
:class:`CorruptStoreError`, never a silently different reward: a JSON Lines
record ends in ``,"crc":N}`` (:func:`encode_line`, :func:`decode_line`), an
SQLite row has a ``crc`` column (:func:`row_crc`).
"""

from __future__ import annotations

import json
import math
import re
import zlib
from collections.abc import Mapping
from typing import Any, Final

from .errors import CorruptStoreError

__all__ = [
    "ARM",
    "CONFIG",
    "DECISION",
    "EXPIRY",
    "FLEET",
    "FORMAT",
    "KINDS",
    "MAX_DEPTH",
    "OUTCOMES",
    "REWARD",
    "VERSION",
    "Row",
    "arm_event",
    "check_event",
    "config_event",
    "decision_event",
    "decode_line",
    "dumps",
    "encode_line",
    "expiry_event",
    "fast_row",
    "fleet_event",
    "loads",
    "reward_event",
    "row_crc",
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
FLEET: Final = 5
KINDS: Final = {
    "decision": DECISION,
    "reward": REWARD,
    "expiry": EXPIRY,
    "config": CONFIG,
    "arm": ARM,
    "fleet": FLEET,
}
#: What a decision closed by ``reward_timeout`` means.
OUTCOMES: Final = ("no_reward", "failure")
#: How deep a context, or any stored value, may nest (lists and mappings).
MAX_DEPTH: Final = 32

#: What the learner needs of an event to rebuild its state, in this order:
#: (seq, kind code, time, decision id, arm, signal (a decision's: its
#: ``learn_from``), value, source, learn, outcome, body, checkpointed).
#: ``body`` is the whole event for config and arm events, else None;
#: ``checkpointed`` says whether the event carries a policy checkpoint;
#: ``seq`` orders the log (a row id or a byte offset).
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
    bool,
]


# -- building ------------------------------------------------------------------


def _head(kind: str, time: float, robot: str) -> dict[str, Any]:
    return {"v": VERSION, "type": kind, "time": time, "robot": robot}


def config_event(
    time: float,
    robot: str,
    *,
    reason: str,
    policy: str,
    policy_config: dict[str, Any],
    settings: Mapping[str, Any],
    checkpoint: dict[str, Any] | None,
) -> dict[str, Any]:
    """A ``config`` event: the policy and options from now on (``reason`` says why)."""
    event = _head("config", time, robot)
    event.update(format=FORMAT, reason=reason, policy=policy, policy_config=policy_config)
    event.update(settings)
    if checkpoint is not None:
        event["checkpoint"] = checkpoint
    return event


def decision_event(
    time: float,
    robot: str,
    *,
    decision_id: str,
    arm: str,
    arm_spec: dict[str, Any],
    context: dict[str, Any],
    propensities: dict[str, float],
    policy: str,
    policy_config: dict[str, Any],
    posteriors: dict[str, list[float]],
    cold_start: bool,
    learn_from: str,
    allowed: list[str] | None,
    checkpoint: dict[str, Any] | None,
) -> dict[str, Any]:
    """A ``decision`` event, with the policy's checkpoint just after the choice (if given)."""
    event = _head("decision", time, robot)
    event.update(
        id=decision_id,
        arm=arm,
        arm_spec=arm_spec,
        context=context,
        propensity=propensities[arm],
        propensities=propensities,
        policy=policy,
        policy_config=policy_config,
        posteriors=posteriors,
        cold_start=cold_start,
        allowed=allowed,
        learn_from=learn_from,
    )
    if checkpoint is not None:
        event["checkpoint"] = checkpoint
    return event


def reward_event(
    time: float,
    robot: str,
    *,
    decision_id: str,
    arm: str,
    signal: str,
    value: float,
    source: str | None,
    learn: bool,
) -> dict[str, Any]:
    """A ``reward`` event: one signal's value for one decision."""
    event = _head("reward", time, robot)
    event.update(id=decision_id, arm=arm, signal=signal, value=value, source=source, learn=learn)
    return event


def expiry_event(
    time: float, robot: str, *, decision_id: str, arm: str, outcome: str, learn: bool
) -> dict[str, Any]:
    """An ``expiry`` event: a decision closed without its learning reward."""
    event = _head("expiry", time, robot)
    value = 0.0 if outcome == "failure" else None
    event.update(id=decision_id, arm=arm, outcome=outcome, value=value, learn=learn)
    return event


def arm_event(
    time: float,
    robot: str,
    *,
    action: str,
    arm: str,
    arm_spec: dict[str, Any],
    options: Any,
    checkpoint: dict[str, Any],
) -> dict[str, Any]:
    """An ``arm`` event: an arm added or removed, with the policy's checkpoint after it."""
    event = _head("arm", time, robot)
    event.update(action=action, arm=arm, arm_spec=arm_spec, options=options, checkpoint=checkpoint)
    return event


def fleet_event(time: float, robot: str, *, batches: list[Any]) -> dict[str, Any]:
    """A ``fleet`` event: the fleet stream's entries a fleet robot applied, in order."""
    event = _head("fleet", time, robot)
    event["batches"] = batches
    return event


# -- encoding --------------------------------------------------------------------


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a finite number")


_DECODER: Final = json.JSONDecoder(parse_constant=_refuse_constant)
_ENCODER: Final = json.JSONEncoder(separators=(",", ":"), allow_nan=False)
_CRC: Final = b',"crc":'


def dumps(value: object) -> str:
    """Compact JSON, refusing NaN and infinities."""
    return _ENCODER.encode(value)


def loads(text: str | bytes, where: str) -> Any:
    """Parse JSON written by :func:`dumps`; anything else is a CorruptStoreError at ``where``."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        return _DECODER.decode(text)
    except (ValueError, RecursionError) as exc:
        problem = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise CorruptStoreError(f"{where}: not a JSON record ({problem})") from None


def encode_line(event: Mapping[str, Any]) -> bytes:
    """One JSON Lines record: the event, its CRC-32 as a last ``crc`` field, a newline."""
    body = _ENCODER.encode(event).encode("ascii")
    return b"%s%s%d}\n" % (body[:-1], _CRC, zlib.crc32(body[:-1]))


def decode_line(line: bytes, where: str) -> Any:
    """The event of a whole JSON Lines record (with its newline), its CRC checked and dropped."""
    cut = line.rfind(_CRC)
    if cut < 0 or line[-2:] != b"}\n":
        raise CorruptStoreError(f"{where}: not a ledger record (no checksum)")
    digits = line[cut + len(_CRC) : -2]
    if not digits.isdigit() or zlib.crc32(memoryview(line)[:cut]) != int(digits):
        raise CorruptStoreError(f"{where}: the record's checksum does not match (damaged)")
    event = loads(line, where)
    if type(event) is dict:
        event.pop("crc", None)
    return event


_NUMBER = rb"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?"
_PLAIN = rb'"([^"\\]*)"'  # a string without escapes
_REWARD_LINE = re.compile(
    rb'\{"v":1,"type":"reward","time":(' + _NUMBER + rb'),"robot":"[^"\\]*","id":' + _PLAIN
    + rb',"arm":' + _PLAIN + rb',"signal":' + _PLAIN + rb',"value":(' + _NUMBER
    + rb'),"source":(?:null|' + _PLAIN + rb'),"learn":(true|false),"crc":([0-9]+)\}\n'
)  # fmt: skip
_DECISION_HEAD = re.compile(
    rb'\{"v":1,"type":"decision","time":(' + _NUMBER + rb'),"robot":"[^"\\]*","id":' + _PLAIN
    + rb',"arm":' + _PLAIN + rb',"arm_spec":\{'
)  # fmt: skip
_DECISION_TAIL = re.compile(
    rb',"cold_start":(?:true|false),"allowed":(?:null|\[[^\]\\]*\]),"learn_from":' + _PLAIN
    + rb',"crc":([0-9]+)\}\n'
)  # fmt: skip


def fast_row(line: bytes, seq: int) -> Row | None:
    """The :data:`Row` of a reward line, or of a decision line without checkpoint, or None.

    Replaying a long JSON Lines log spends its time parsing JSON; the two
    most common records, as :func:`encode_line` writes them, are read with a
    regular expression instead: the checksum, the types and the values the
    state is rebuilt from are checked as :func:`check_event` checks them. A
    decision's other fields are checked when it is read. None means "parse
    it in full" (any other record, or one this cannot vouch for).
    """
    if line.startswith(b'{"v":1,"type":"reward"'):
        match = _REWARD_LINE.fullmatch(line)
        if match is None:
            return None
        time, did, arm, signal, value, source, learn, crc = match.groups()
        if zlib.crc32(memoryview(line)[: match.start(8) - 7]) != int(crc):
            return None
        at, number, learnt = float(time), float(value), learn == b"true"
        if not (math.isfinite(at) and math.isfinite(number)) or (
            learnt and not 0.0 <= number <= 1.0
        ):
            return None
        return (
            seq, REWARD, at, did.decode(), arm.decode(), signal.decode(), number,
            None if source is None else source.decode(), learnt, None, None, False,
        )  # fmt: skip
    if line.startswith(b'{"v":1,"type":"decision"'):
        head = _DECISION_HEAD.match(line)
        cut = line.rfind(b',"cold_start":')
        tail = None if head is None or cut < 0 else _DECISION_TAIL.fullmatch(line, cut)
        if tail is None:
            return None
        assert head is not None
        if zlib.crc32(memoryview(line)[: tail.start(2) - 7]) != int(tail.group(2)):
            return None
        at = float(head.group(1))
        if not math.isfinite(at):
            return None
        return (
            seq, DECISION, at, head.group(2).decode(), head.group(3).decode(),
            tail.group(1).decode(), None, None, False, None, None, False,
        )  # fmt: skip
    return None


def row_crc(values: tuple[Any, ...]) -> int:
    """The CRC-32 of an SQLite row's values (as SQLite returns them)."""
    return zlib.crc32(repr(values).encode("utf-8"))


# -- checking --------------------------------------------------------------------

_REQUIRED: Final[dict[str, dict[str, tuple[type, ...]]]] = {
    "config": {
        "format": (str,),
        "policy": (str,),
        "policy_config": (dict,),
        "learn_from": (str,),
        "timeout_outcome": (str,),
        "reason": (str,),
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
    "fleet": {"batches": (list,)},
}

# Exact types: events come from JSON, whose numbers are int or float and
# never bool unless written as true/false.
_FIELDS: Final = {
    kind: tuple((name, frozenset(types)) for name, types in fields.items())
    for kind, fields in _REQUIRED.items()
}
_NUMBERS: Final = frozenset({float, int})


def check_event(event: object, where: str | tuple[str, int]) -> dict[str, Any]:
    """``event`` if it is a well-formed event of this format version, else CorruptStoreError.

    Beyond the fields' types: a decision's propensity is in [0, 1]; a
    reward's value is finite, and in [0, 1] if the policy learnt from it; an
    expiry's outcome is one of :data:`OUTCOMES` and its value 0.0 (failure)
    or null. ``where`` names the record: a string, or (file, line number).
    """
    problem = _problem(event)
    if problem is None:
        return event  # type: ignore[return-value]
    place = where if isinstance(where, str) else f"{where[0]}:{where[1]}"
    raise CorruptStoreError(f"{place}: {problem}")


def _problem(event: object) -> str | None:
    """What is wrong with an event, or None."""
    if type(event) is not dict:
        return f"an event must be a JSON object, got {event!r:.80}"
    version = event.get("v")
    if version != VERSION or type(version) is not int:
        return f"event format version {version!r}; this speechbandit reads version {VERSION}"
    kind = event.get("type")
    fields = _FIELDS.get(kind) if isinstance(kind, str) else None
    if fields is None:
        return f"unknown event type {kind!r:.40}"
    time = event.get("time")
    if type(time) not in _NUMBERS or not math.isfinite(time):  # type: ignore[arg-type]
        return f"{kind} event without a valid 'time': {time!r:.40}"
    if type(event.get("robot")) is not str:
        return f"{kind} event without a 'robot' id"
    for name, types in fields:
        if type(event.get(name)) not in types:
            return f"{kind} event has a malformed {name!r}: {event.get(name)!r:.80}"
    if type(event.get("checkpoint", {})) is not dict:
        return f"{kind} event has a malformed checkpoint"
    return _values_problem(str(kind), event)


def _values_problem(kind: str, event: dict[str, Any]) -> str | None:
    if kind == "config":
        if event["format"] != FORMAT:
            return f"not a speechbandit ledger (format {event['format']!r:.40})"
        if event["timeout_outcome"] not in OUTCOMES:
            return f"config event has an unknown timeout_outcome {event['timeout_outcome']!r:.40}"
        timeout = event.get("reward_timeout")
        if timeout is not None and (type(timeout) not in _NUMBERS or not 0 < timeout < math.inf):
            return f"config event has a bad reward_timeout {timeout!r:.40}"
    elif kind == "decision":
        if not 0.0 <= event["propensity"] <= 1.0:
            return f"decision event has a propensity outside [0, 1]: {event['propensity']!r}"
    elif kind == "reward":
        value = event["value"]
        if not math.isfinite(value) or (event["learn"] and not 0.0 <= value <= 1.0):
            return f"reward event has a value the learner would refuse: {value!r}"
        source = event.get("source")
        if source is not None and type(source) is not str:
            return f"reward event has a malformed 'source': {source!r:.40}"
    elif kind == "expiry":
        outcome = event["outcome"]
        if outcome not in OUTCOMES:
            return f"expiry event has an unknown outcome {outcome!r:.40}"
        expected = 0.0 if outcome == "failure" else None
        if event.get("value") != expected or (event["learn"] and outcome != "failure"):
            return f"expiry event's value or learn flag does not fit its outcome {outcome!r}"
    elif kind == "fleet":
        return None  # the batches are checked by the fleet policy that replays them
    elif event["action"] not in ("add", "remove"):
        return f"arm event has an unknown action {event['action']!r:.40}"
    return None


def row_of(seq: int, event: Mapping[str, Any], checkpointed: bool) -> Row:
    """The :data:`Row` of a checked event (its checkpoint already taken out)."""
    kind = KINDS[event["type"]]
    value = event.get("value")
    return (
        seq,
        kind,
        float(event["time"]),
        event.get("id"),
        event.get("arm"),
        event["learn_from"] if kind == DECISION else event.get("signal"),
        None if value is None else float(value),
        event.get("source"),
        bool(event.get("learn", False)),
        event.get("outcome"),
        dict(event) if kind in (CONFIG, ARM) else None,
        checkpointed,
    )
