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

On disk (format 2) every record carries its sequence number (1, 2, 3...)
inside a CRC-32 of its bytes, and a hash-chain link covering every record
before it (:func:`chain_of`); checkpoints record the count and the chain head.
A JSON Lines record is ``{"seq":N,`` + the event + ``,"chain":"…","crc":N}``
(:func:`encode_line`, :func:`decode_line`, :func:`line_link`); an SQLite row
has ``chain`` and ``crc`` columns (:func:`row_values`, :func:`row_link`,
:func:`row_crc`), its body and checkpoint a CRC with the sequence number
(:func:`text_crc`). So a flipped byte, or a record removed, moved or repeated,
is a :class:`CorruptStoreError`, never a silently different log.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import zlib
from collections.abc import Mapping
from typing import Any, Final

from ..errors import InvalidArgumentError
from .errors import CorruptStoreError

__all__ = [
    "ARM",
    "CONFIG",
    "DECISION",
    "EXPIRY",
    "FLEET",
    "FORMAT",
    "GENESIS",
    "KINDS",
    "MAX_DEPTH",
    "OUTCOMES",
    "REWARD",
    "VERSION",
    "RawJSON",
    "Row",
    "arm_event",
    "check_event",
    "config_event",
    "decision_event",
    "chain_of",
    "decode_line",
    "dumps",
    "encode_body",
    "encode_event",
    "encode_line",
    "expiry_event",
    "fast_row",
    "fleet_event",
    "json_copy",
    "line_link",
    "line_seq",
    "loads",
    "raw_json",
    "reward_event",
    "row_crc",
    "row_link",
    "row_of",
    "row_values",
    "split_line",
    "strict_dumps",
    "text_crc",
]

FORMAT: Final = "speechbandit.ledger"
#: The event format written (version 1: speechbandit 0.2, without sequence numbers
#: and chain; read by :func:`~speechbandit.ledger.upgrade_store` only).
VERSION: Final = 2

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
    arm_spec: dict[str, Any] | RawJSON,
    context: dict[str, Any],
    propensities: dict[str, float],
    policy: str,
    policy_config: dict[str, Any] | RawJSON,
    posteriors: dict[str, list[float]],
    cold_start: bool,
    learn_from: str,
    allowed: list[str] | None,
    checkpoint: dict[str, Any] | None,
) -> dict[str, Any]:
    """A ``decision`` event, with the policy's checkpoint just after the choice (if given).

    ``arm_spec`` and ``policy_config`` may be given encoded once
    (:func:`raw_json`): they repeat unchanged from decision to decision.
    """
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

_orjson: Any
try:  # the ``fast`` extra: the same JSON, several times faster
    import orjson as _orjson
except ImportError:  # pragma: no cover - the stdlib fallback is tested by switching it off
    _orjson = None


def _refuse_constant(name: str) -> float:
    raise InvalidArgumentError(f"{name} is not a finite number")


_DECODER: Final = json.JSONDecoder(parse_constant=_refuse_constant)


def _plain(value: object) -> Any:
    if type(value) is RawJSON:
        return value.value
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


_ENCODER: Final = json.JSONEncoder(
    separators=(",", ":"), allow_nan=False, ensure_ascii=False, default=_plain
)
_CRC: Final = b',"crc":'
_CHAIN: Final = b',"chain":"'
#: The chain value before a store's first record.
GENESIS: Final = bytes(8)


class RawJSON:
    """A JSON-ready value with its JSON encoded once (see :func:`raw_json`)."""

    __slots__ = ("fragment", "value")

    def __init__(self, value: object) -> None:
        self.value = value
        self.fragment = None if _orjson is None else _orjson.Fragment(strict_dumps(value))


def _refuse(value: object) -> Any:
    """orjson's fallback for what it does not encode natively: float subclasses (numpy)."""
    if type(value) is RawJSON:
        return value.fragment
    if isinstance(value, float):
        number = float(value)
        if math.isfinite(number):
            return number
        raise ValueError(f"{number!r} is not a finite number")
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def strict_dumps(value: object) -> bytes:
    """Compact UTF-8 JSON by the standard library, refusing NaN and infinities.

    The reference encoder: :func:`dumps` gives the same format, through
    orjson when it is installed (extra ``fast``).
    """
    return _ENCODER.encode(value).encode("utf-8")


def dumps(value: object) -> bytes:
    """Compact UTF-8 JSON; through orjson (extra ``fast``) if installed, else the stdlib.

    Both write the same format: compact separators, keys in insertion
    order, non-ASCII text as UTF-8, floats by their shortest repr (orjson
    writes an exponent as ``1e-7`` where the stdlib writes ``1e-07``: the
    same number). orjson writes NaN and infinities as ``null``, so values
    that might hold them are checked before (the learner checks contexts and
    propensities; checkpoints go through :func:`strict_dumps`).
    """
    if _orjson is None:
        return _ENCODER.encode(value).encode("utf-8")
    return bytes(_orjson.dumps(value, default=_refuse))


def encode_event(event: Mapping[str, Any]) -> bytes:
    """An event's JSON: :func:`dumps` for decisions, rewards and expiries, strict for the rest.

    Config, arm and fleet events and anything carrying a checkpoint (rare,
    and holding the policy's state: 128-bit generator states, values that
    must not turn into ``null``; a fleet event may hold a fleet snapshot, a
    stored policy) go through :func:`strict_dumps`; so does an event orjson
    cannot encode (an integer beyond 64 bits).
    """
    if _orjson is None or "checkpoint" in event or event["type"] in ("config", "arm", "fleet"):
        return strict_dumps(event)
    try:
        return bytes(_orjson.dumps(event, default=_refuse))
    except TypeError:
        return strict_dumps(event)


def raw_json(value: object) -> RawJSON:
    """``value`` encoded once, to be embedded as it is in later events (no re-encoding).

    orjson writes the text encoded here; the stdlib encodes ``value`` each
    time, to the same text.
    """
    return RawJSON(value)


def json_copy(value: object) -> Any:
    """A deep copy of a JSON-ready ``value`` through :func:`dumps` (TypeError or ValueError)."""
    text = dumps(value)
    return _DECODER.decode(text.decode("utf-8")) if _orjson is None else _orjson.loads(text)


def loads(text: str | bytes, where: str) -> Any:
    """Parse JSON written by :func:`dumps`; anything else is a CorruptStoreError at ``where``."""
    try:
        if isinstance(text, bytes):
            text = text.decode("utf-8")
        return _DECODER.decode(text)
    except (ValueError, RecursionError) as exc:
        problem = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        raise CorruptStoreError(f"{where}: not a JSON record ({problem})") from None


def chain_of(previous: bytes, data: bytes | memoryview) -> bytes:
    """The next link of a store's hash chain: BLAKE2b (8 bytes) of the previous link and ``data``.

    Every record's link covers the one before it, so a record removed,
    reordered, repeated or replaced anywhere changes every later link; a
    checkpoint records the link at its place (the chain head) and its count.
    """
    digest = hashlib.blake2b(previous, digest_size=8)
    digest.update(data)
    return digest.digest()


def encode_line(event: Mapping[str, Any], seq: int, previous: bytes) -> tuple[bytes, bytes]:
    """One JSON Lines record of format 2 and its chain link.

    The line is ``{"seq":N,`` then the event's fields, then ``"chain"``
    (:func:`chain_of` the previous link and the bytes before it, in hex) and
    ``"crc"`` (the CRC-32 of every byte before it, the sequence number and
    the link included), and a newline.
    """
    return encode_body(b'{"seq":%d,' % seq + encode_event(event)[1:-1], previous)


def encode_body(head: bytes, previous: bytes) -> tuple[bytes, bytes]:
    """A line from ``head`` (a JSON object without its closing brace): chain, CRC, newline."""
    link = chain_of(previous, head)
    body = b'%s,"chain":"%s"' % (head, link.hex().encode("ascii"))
    return b"%s%s%d}\n" % (body, _CRC, zlib.crc32(body)), link


def decode_line(line: bytes, where: str) -> Any:
    """The event of a whole JSON Lines record (with its newline), its CRC checked.

    The store's fields (``seq``, ``chain``, ``crc``) stay in the dict; see
    :func:`split_line` for them.
    """
    cut = line.rfind(_CRC)
    if cut < 0 or line[-2:] != b"}\n":
        raise CorruptStoreError(f"{where}: not a ledger record (no checksum)")
    digits = line[cut + len(_CRC) : -2]
    if not digits.isdigit() or zlib.crc32(memoryview(line)[:cut]) != int(digits):
        raise CorruptStoreError(f"{where}: the record's checksum does not match (damaged)")
    event = loads(line, where)
    if type(event) is not dict:
        raise CorruptStoreError(f"{where}: an event must be a JSON object")
    return event


def line_link(line: bytes, previous: bytes, where: str) -> bytes:
    """The chain link a (CRC-checked) line holds, checked against ``previous``."""
    cut = line.rfind(_CHAIN)
    stored = line[cut + len(_CHAIN) : cut + len(_CHAIN) + 16]
    if cut < 0 or chain_of(previous, memoryview(line)[:cut]).hex().encode() != stored:
        raise CorruptStoreError(
            f"{where}: the hash chain breaks here (a record before it was removed, "
            "reordered, repeated or changed)"
        )
    return bytes.fromhex(stored.decode("ascii"))


def split_line(event: dict[str, Any], where: str) -> tuple[int, dict[str, Any]]:
    """A decoded line's sequence number, and its event without the store's fields."""
    seq = event.pop("seq", None)
    event.pop("crc", None)
    if type(event.pop("chain", None)) is not str or type(seq) is not int or seq < 1:
        raise CorruptStoreError(f"{where}: a record without its sequence number or chain link")
    return seq, event


_NUMBER = rb"-?(?:0|[1-9][0-9]*)(?:\.[0-9]+)?(?:[eE][+-]?[0-9]+)?"
_PLAIN = rb'"([^"\\]*)"'  # a string without escapes
_STORE = rb',"chain":"[0-9a-f]{16}","crc":([0-9]+)\}\n'
_REWARD_LINE = re.compile(
    rb'\{"seq":([1-9][0-9]*),"v":2,"type":"reward","time":(' + _NUMBER
    + rb'),"robot":"[^"\\]*","id":' + _PLAIN + rb',"arm":' + _PLAIN + rb',"signal":' + _PLAIN
    + rb',"value":(' + _NUMBER + rb'),"source":(?:null|' + _PLAIN + rb'),"learn":(true|false)'
    + _STORE
)  # fmt: skip
_DECISION_HEAD = re.compile(
    rb'\{"seq":([1-9][0-9]*),"v":2,"type":"decision","time":(' + _NUMBER
    + rb'),"robot":"[^"\\]*","id":' + _PLAIN + rb',"arm":' + _PLAIN + rb',"arm_spec":\{'
)  # fmt: skip
_DECISION_TAIL = re.compile(
    rb',"cold_start":(?:true|false),"allowed":(?:null|\[[^\]\\]*\]),"learn_from":' + _PLAIN
    + _STORE
)  # fmt: skip
_SEQ = re.compile(rb'\{"seq":([1-9][0-9]*),')


def line_seq(line: bytes) -> int | None:
    """The sequence number a line starts with, or None (read without parsing the line)."""
    match = _SEQ.match(line)
    return None if match is None else int(match.group(1))


def fast_row(line: bytes, seq: int, expected: int | None = None) -> Row | None:
    """The :data:`Row` of a reward line, or of a decision line without checkpoint, or None.

    Replaying a long JSON Lines log spends its time parsing JSON; the two
    most common records, as :func:`encode_line` writes them, are read with a
    regular expression instead: the checksum, the sequence number (which
    must be ``expected``, by default ``seq``), the types and the values the
    state is rebuilt from are checked as :func:`check_event` checks them;
    the row's position is ``seq``. A decision's other fields are
    checked when it is read. None means "parse it in full" (any other
    record, or one this cannot vouch for).
    """
    if line.find(b'"v":2,"type":"reward",', 0, 48) > 0:
        match = _REWARD_LINE.fullmatch(line)
        if match is None or int(match.group(1)) != (seq if expected is None else expected):
            return None
        _, time, did, arm, signal, value, source, learn, crc = match.groups()
        if zlib.crc32(memoryview(line)[: match.start(9) - 7]) != int(crc):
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
    if line.find(b'"v":2,"type":"decision",', 0, 48) > 0:
        head = _DECISION_HEAD.match(line)
        cut = line.rfind(b',"cold_start":')
        tail = None if head is None or cut < 0 else _DECISION_TAIL.fullmatch(line, cut)
        number = seq if expected is None else expected
        if tail is None or int(head.group(1)) != number:  # type: ignore[union-attr]
            return None
        assert head is not None
        if zlib.crc32(memoryview(line)[: tail.start(2) - 7]) != int(tail.group(2)):
            return None
        at = float(head.group(2))
        if not math.isfinite(at):
            return None
        return (
            seq, DECISION, at, head.group(3).decode(), head.group(4).decode(),
            tail.group(1).decode(), None, None, False, None, None, False,
        )  # fmt: skip
    return None


def row_values(seq: int, event: Mapping[str, Any]) -> tuple[Any, ...]:
    """An SQLite ``events`` row's values as the snapshot query returns them (a :data:`Row`).

    ``body`` is None (the query's ``NULL``); the row's chain link and CRC
    follow these values in the table.
    """
    kind = event["type"]
    value = event.get("value")
    return (
        seq,
        KINDS[kind],
        float(event["time"]),
        event.get("id"),
        event.get("arm"),
        event["learn_from"] if kind == "decision" else event.get("signal"),
        None if value is None else float(value),
        event.get("source"),
        int(bool(event.get("learn", False))),
        event.get("outcome"),
        None,
        int("checkpoint" in event),
    )


def row_crc(values: tuple[Any, ...]) -> int:
    """The CRC-32 of an SQLite row's values (as SQLite returns them, its ``seq`` first)."""
    return zlib.crc32(repr(values).encode("utf-8"))


def text_crc(seq: int, text: bytes) -> int:
    """The CRC-32 of a stored JSON text and the sequence number of its event."""
    return zlib.crc32(text, zlib.crc32(b"%d:" % seq))


def row_link(previous: bytes, values: tuple[Any, ...], body_crc: int, state_crc: int) -> bytes:
    """An SQLite row's chain link: the previous link, its values, its body's and state's CRCs."""
    return chain_of(previous, b"%s|%d|%d" % (repr(values).encode("utf-8"), body_crc, state_crc))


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


def check_event(
    event: object, where: str | tuple[str, int], version: int = VERSION
) -> dict[str, Any]:
    """``event`` if it is a well-formed event of this format version, else CorruptStoreError.

    Beyond the fields' types: a decision's propensity is in [0, 1]; a
    reward's value is finite, and in [0, 1] if the policy learnt from it; an
    expiry's outcome is one of :data:`OUTCOMES` and its value 0.0 (failure)
    or null. ``where`` names the record: a string, or (file, line number).
    """
    problem = _problem(event, version)
    if problem is None:
        return event  # type: ignore[return-value]
    place = where if isinstance(where, str) else f"{where[0]}:{where[1]}"
    raise CorruptStoreError(f"{place}: {problem}")


def _problem(event: object, expected: int) -> str | None:
    """What is wrong with an event, or None."""
    if type(event) is not dict:
        return f"an event must be a JSON object, got {event!r:.80}"
    version = event.get("v")
    if version != expected or type(version) is not int:
        return f"event format version {version!r}; this speechbandit reads version {expected}"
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
