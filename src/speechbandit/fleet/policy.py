"""A policy that several robots learn together, in the fleet stream's order.

:class:`FleetPolicy` wraps the policy the robots share (a
:class:`~speechbandit.ThompsonSampling`, say) and keeps two copies of it:

- the **fleet posterior**: every reward on the fleet stream folded in stream
  order, each ``(robot, incarnation, seq)`` at most once. Two robots that have
  read the same prefix of the stream hold the same fleet posterior, bit for
  bit, whatever the forgetting factor, because they applied the same updates
  in the same order;
- the **live posterior** the robot decides with: the fleet posterior plus the
  robot's own rewards that have not yet come back from the stream, applied in
  the order they were earned. While Redis is reachable that tail is a few
  milliseconds long; while the robot is cut off it is everything the robot
  learnt alone, so it keeps learning from its own visitors.

When the robot's own rewards come back from the stream they move from the
tail into the fleet posterior; when another robot's reward lands before them,
the live posterior is rebuilt as fleet posterior + tail, so it always equals
what the stream order says. The robot's random generator is never shared:
each robot draws its own Thompson samples.

Entries from the stream are checked as they are read (:meth:`FleetPolicy.receive`,
outside the learner's lock) and taken in between the learner's calls
(:meth:`FleetPolicy.absorb`); what was taken in is handed to the ledger
(:meth:`FleetPolicy.take_unlogged`) and written as a ``fleet`` event before
the learner's next event, and opening replays it in place
(:meth:`FleetPolicy.replay_logged`). So the ledger's checkpoints follow the
usual cadence, and a restarted robot resumes from its own files exactly, then
reads the stream on from the position its log reached.

The stored form (both copies, the stream position, the per-robot counters,
the unpublished tail and the robot's own rewards the stream echoed in the
last :data:`RESEND_SECONDS`, which it re-sends when it restarts or Redis
does) is what a checkpoint holds. While the tail is longer than
:data:`TAIL_IN_CHECKPOINT` (a robot cut off from Redis) no checkpoint is
taken: the tail is then stored once, as the ledger's own reward events, and
opening replays them.

A :class:`~speechbandit.ColdStart` inside the shared policy is one cold start
for the whole fleet: each robot publishes its cold-start pulls, and every
robot counts everyone's (:meth:`speechbandit.ColdStart.note_pull`).
"""

from __future__ import annotations

import hashlib
import json
import secrets
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import datetime
from typing import Any, ClassVar, Final

import attrs

from ..arms import Arm
from ..beta import Beta
from ..errors import InvalidArgumentError, InvalidDataError, StateFormatError
from ..policies._registry import PolicyTags, Registered
from ..protocols import BayesianPolicy, Context, PersistentPolicy
from .events import MAX_ENTRY_BYTES, FleetEvent, check_context, decode, encode

__all__ = ["RESEND_SECONDS", "TAIL_IN_CHECKPOINT", "Applied", "FleetPolicy"]

#: How long a robot keeps its own rewards after the stream echoed them, to send
#: them again if Redis restarts having lost them (appendfsync everysec loses at
#: most about two seconds), measured back from the newest echoed one.
RESEND_SECONDS: Final = 10.0
#: The longest unpublished tail a checkpoint holds; beyond it checkpoints wait.
TAIL_IN_CHECKPOINT: Final = 64
#: How far one robot identity's sequence number may jump between two entries.
MAX_SEQ_STEP: Final = 1000
_MAX_RECENT: Final = 10_000

_FORMAT: Final = "speechbandit.policy"
_SNAPSHOT_FIELDS: Final = (("policy", "fleet"), ("seen", "seen"), ("position", "position"))
_VERSION: Final = 1


@attrs.frozen
class Applied:
    """What one :meth:`FleetPolicy.apply` did: the rewards it applied and the entries it refused."""

    events: list[FleetEvent]
    problems: list[str]


def _stream_id(text: object) -> tuple[int, int]:
    if not isinstance(text, str):
        raise InvalidArgumentError(f"a stream id is text, got {text!r}")
    ms, _, seq = text.partition("-")
    if not ms.isdigit() or not seq.isdigit():
        raise InvalidArgumentError(f"bad stream id {text!r}")
    return int(ms), int(seq)


def later(a: str, b: str) -> bool:
    """Whether stream id ``a`` comes after ``b``."""
    return _stream_id(a) > _stream_id(b)


class FleetPolicy(Registered):
    """The shared policy of one robot of a fleet (see the module docstring).

    Parameters
    ----------
    policy : PersistentPolicy
        The policy every robot of the fleet runs, configured alike (a
        :class:`~speechbandit.ColdStart` around it makes one cold start for
        the fleet). Its stored form must keep its random generator under
        ``state["rng"]`` (every speechbandit policy does).
    robot_id : str
        This robot's name in the fleet.
    reseed : bool
        Derive this robot's random generators from the policy's and the
        robot id, so robots given the same seed draw differently (the
        default; :meth:`from_dict` keeps the stored ones).

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, ThompsonSampling
    >>> from speechbandit.fleet import FleetPolicy
    >>> policy = FleetPolicy(ThompsonSampling(SPEECH_ARMS, seed=1), robot_id="sota-1")
    >>> policy.update("ND", 1.0, timestamp=1.0)    # learnt alone until the stream echoes it
    >>> [event.arm for event in policy.unpublished()]
    ['ND']
    >>> policy.posterior("ND"), policy.fleet_posteriors()["ND"]
    (Beta(alpha=2.0, beta=1.0), Beta(alpha=1.0, beta=1.0))
    """

    kind: ClassVar[str] = "fleet"
    name: ClassVar[str] = "fleet"
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(wraps=True)

    def __init__(self, policy: PersistentPolicy, *, robot_id: str, reseed: bool = True) -> None:
        if not isinstance(policy, PersistentPolicy) or isinstance(policy, FleetPolicy):
            raise InvalidArgumentError(
                f"FleetPolicy wraps a storable policy (not another FleetPolicy), got {policy!r}"
            )
        if not isinstance(robot_id, str) or not robot_id.strip() or len(robot_id) > 128:
            raise InvalidArgumentError(f"robot_id must be a non-empty string, got {robot_id!r}")
        from ..policies import ColdStart, policy_from_dict

        stored = policy.to_dict()
        if "rng" not in stored.get("state", {}):
            raise InvalidArgumentError(
                f"{type(policy).__name__} keeps no random generator in its stored form"
            )
        self._robot = robot_id
        self._incarnation = secrets.token_hex(8)
        self._origin = _fresh_draws(json.loads(json.dumps(stored)))
        if reseed:
            policy = policy_from_dict(_robot_rngs(stored, robot_id))
        self._live: PersistentPolicy = policy
        self._cold = isinstance(policy, ColdStart)
        self._fleet: PersistentPolicy = policy_from_dict(self._origin)
        self._seq = 0
        self._seen: dict[str, int] = {}
        self._position = "0-0"
        self._tail: list[FleetEvent] = []
        self._recent: list[FleetEvent] = []
        self._applied = 0
        self._lock = threading.RLock()
        self._listeners: list[Callable[[], None]] = []
        self._appliers: list[Callable[[Applied], None]] = []
        self._inbox: list[tuple[str, Any]] = []
        self._inbox_lock = threading.Lock()
        self._unlogged: list[Any] = []

    def listen(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` (no arguments, quickly) after each entry this robot has to publish."""
        self._listeners.append(callback)

    def listen_applied(self, callback: Callable[[Applied], None]) -> None:
        """Call ``callback`` with what each :meth:`absorb` applied and refused."""
        self._appliers.append(callback)

    def __repr__(self) -> str:
        return f"FleetPolicy({self._live!r}, robot_id={self._robot!r})"

    # -- what the robot uses -------------------------------------------------

    @property
    def policy(self) -> PersistentPolicy:
        """The live policy the robot decides with."""
        return self._live

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The fleet's arms (fixed for the fleet's lifetime)."""
        return self._live.arms

    @property
    def robot_id(self) -> str:
        """This robot's name in the fleet."""
        return self._robot

    @property
    def source(self) -> str:
        """This robot's identity on the stream: its id and this ledger's incarnation."""
        return f"{self._robot}#{self._incarnation}"

    @property
    def bayesian(self) -> bool:
        """Whether the shared policy keeps Beta posteriors (a contextual one does not)."""
        return isinstance(self._live, BayesianPolicy)

    @property
    def fleet_cold_start(self) -> bool:
        """Whether the shared policy holds the cold start, counted across the fleet."""
        return self._cold

    def is_cold_start(self, allowed: Iterable[Arm | str] | None = None) -> bool:
        """Whether the next choice with this ``allowed`` is a (fleet) cold-start pull."""
        check = getattr(self._live, "is_cold_start", None)
        return bool(check(allowed)) if callable(check) else False

    def remaining(self) -> dict[str, int]:
        """The fleet cold start's pulls left, by arm, as this robot knows them (empty without)."""
        with self._lock:
            counts = getattr(self._live, "remaining", None)
            return dict(counts()) if callable(counts) else {}

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """The live policy's choice (a fleet cold-start pull is published)."""
        with self._lock:
            self._shareable(context)
            cold = self._cold and self.is_cold_start(allowed)
            arm = self._live.select(context, allowed=allowed)
            if cold:
                self._seq += 1
                self._tail.append(
                    FleetEvent(self.source, self._seq, "decision", arm.name, time.time())
                )
        if cold:
            for callback in self._listeners:
                callback()
        return arm

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The live policy's propensities, by arm name."""
        with self._lock:
            self._shareable(context)
            return self._live.propensities(context, allowed=allowed)

    @staticmethod
    def _shareable(context: Context | None) -> dict[str, Any]:
        """The context as the fleet entries carry it, refused before anything changes if not."""
        if context is None:
            return {}
        try:
            shared = check_context(context)
        except (InvalidDataError, TypeError, ValueError) as exc:
            raise InvalidArgumentError(
                f"the context cannot be shared with the fleet: {exc}"
            ) from None
        if len(json.dumps(shared)) > MAX_ENTRY_BYTES - 512:
            raise InvalidArgumentError(
                f"the decision's context is too large to share with the fleet "
                f"(entries are at most {MAX_ENTRY_BYTES} bytes)"
            )
        return shared

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Learn from one of this robot's rewards now; it is published to the fleet later."""
        from ..policies._base import check_timestamp

        with self._lock:
            when = check_timestamp(timestamp)
            name = arm if isinstance(arm, str) else getattr(arm, "name", "")
            shared = self._shareable(context)
            event = FleetEvent(self.source, self._seq + 1, "reward", str(name), when, 0.0, shared)
            self._live.update(arm, reward, context=context, timestamp=when)
            self._seq += 1
            self._tail.append(attrs.evolve(event, value=float(reward)))
        for callback in self._listeners:
            callback()

    def posterior(self, arm: Arm | str) -> Beta:
        """The live posterior of ``arm``."""
        with self._lock:
            return self._bayesian(self._live).posterior(arm)

    def posteriors(self) -> dict[str, Beta]:
        """The live posteriors, by arm name."""
        with self._lock:
            return self._bayesian(self._live).posteriors()

    def fleet_posteriors(self) -> dict[str, Beta]:
        """The fold of the stream read so far, by arm name (the same on every robot)."""
        with self._lock:
            return self._bayesian(self._fleet).posteriors()

    @staticmethod
    def _bayesian(policy: PersistentPolicy) -> BayesianPolicy:
        if not isinstance(policy, BayesianPolicy):
            raise InvalidArgumentError(f"{type(policy).__name__} keeps no posterior")
        return policy

    def add_arm(self, arm: Arm, **options: Any) -> None:
        """Refused: every robot of a fleet must have the same arms."""
        raise InvalidArgumentError("a fleet's arms are fixed: start a new fleet to change them")

    def remove_arm(self, arm: Arm | str) -> None:
        """Refused: every robot of a fleet must have the same arms."""
        raise InvalidArgumentError("a fleet's arms are fixed: start a new fleet to change them")

    # -- the stream ----------------------------------------------------------

    @property
    def position(self) -> str:
        """The id of the last stream entry applied (``"0-0"`` before any)."""
        with self._lock:
            return self._position

    @property
    def applied(self) -> int:
        """How many stream entries this robot has applied since it was created."""
        with self._lock:
            return self._applied

    def unpublished(self) -> list[FleetEvent]:
        """This robot's entries not yet read back from the stream, oldest first."""
        with self._lock:
            return list(self._tail)

    def resend(self) -> list[FleetEvent]:
        """What to send again after a restart (of the robot or of Redis): the recent echoes."""
        with self._lock:
            return list(self._recent)

    def seen(self) -> dict[str, int]:
        """For each robot identity, the last of its sequence numbers applied."""
        with self._lock:
            return dict(self._seen)

    def check(
        self,
        entries: Sequence[tuple[str, Mapping[Any, Any]]],
        *,
        now: float | None = None,
        key: bytes | None = None,
        fleet: str = "",
    ) -> list[tuple[str, FleetEvent | None, str | None]]:
        """Decode stream entries ``(id, fields)``: ``(id, event or None, problem or None)``.

        Changes nothing: a reader calls it without holding any lock.
        """
        names = [arm.name for arm in self.arms]
        checked: list[tuple[str, FleetEvent | None, str | None]] = []
        for entry_id, fields in entries:
            try:
                _stream_id(entry_id)
            except ValueError as exc:
                checked.append(("", None, f"entry {str(entry_id)[:40]!r}: {exc}"))
                continue
            try:
                event = decode(fields, names, now=now, key=key, fleet=fleet)
            except InvalidDataError as exc:
                checked.append((entry_id, None, f"entry {entry_id}: {exc}"))
                continue
            checked.append((entry_id, event, None))
        return checked

    def apply(
        self,
        entries: Sequence[tuple[str, Mapping[Any, Any]]],
        *,
        now: float | None = None,
        key: bytes | None = None,
        fleet: str = "",
    ) -> Applied:
        """Apply stream entries ``(id, fields)`` at once, in order: what was applied and refused.

        An entry that does not decode (:func:`~speechbandit.fleet.events.decode`)
        is skipped, never applied; so is one already applied (by identity),
        one at or before :attr:`position`, and one whose sequence number jumps
        more than :data:`MAX_SEQ_STEP` past its robot's last. Nothing is
        logged (see :meth:`receive` and :meth:`absorb` for a learner's robot).
        """
        checked = self.check(entries, now=now, key=key, fleet=fleet)
        with self._lock:
            return self._incorporate(checked, log=False)

    def receive(
        self,
        entries: Sequence[tuple[str, Mapping[Any, Any]]],
        *,
        now: float | None = None,
        key: bytes | None = None,
        fleet: str = "",
    ) -> None:
        """Check entries read from the stream and queue them for the next :meth:`absorb`."""
        checked = self.check(entries, now=now, key=key, fleet=fleet)
        with self._inbox_lock:
            self._inbox.append(("entries", checked))

    def receive_snapshot(self, snapshot: Mapping[str, Any]) -> None:
        """Queue a start from a fleet snapshot (the stream was trimmed past our position)."""
        _read_snapshot(snapshot, self._live)  # refused now if it does not read
        with self._inbox_lock:
            self._inbox.append(("snapshot", json.loads(json.dumps(dict(snapshot)))))

    @property
    def waiting(self) -> bool:
        """Whether received entries wait for :meth:`absorb`."""
        return bool(self._inbox)

    def absorb(self) -> Applied:
        """Apply what :meth:`receive` queued (call it holding the learner's lock).

        It is recorded for the ledger (:meth:`take_unlogged`), which writes it
        before its next event, so replaying the log applies it in the same place.
        """
        if not self._inbox:
            return Applied([], [])
        with self._inbox_lock:
            items, self._inbox = self._inbox, []
        events: list[FleetEvent] = []
        problems: list[str] = []
        with self._lock:
            for kind, item in items:
                if kind == "snapshot":
                    self._restart(item, log=True)
                else:
                    done = self._incorporate(item, log=True)
                    events += done.events
                    problems += done.problems
        result = Applied(events, problems)
        for callback in self._appliers:
            callback(result)
        return result

    def take_unlogged(self) -> list[Any]:
        """What :meth:`absorb` applied since the last call, as a ``fleet`` event's batches."""
        with self._lock:
            batches, self._unlogged = self._unlogged, []
        return batches

    def replay_logged(self, event: Mapping[str, Any]) -> None:
        """Apply a ``fleet`` event of the ledger again, as :meth:`absorb` first did."""
        batches = event.get("batches")
        if not isinstance(batches, list):
            raise StateFormatError("a fleet event without its batches")
        names = [arm.name for arm in self.arms]
        with self._lock:
            for batch in batches:
                if not isinstance(batch, list) or len(batch) < 2:
                    raise StateFormatError(f"a malformed fleet batch: {batch!r:.80}")
                if batch[0] == "snapshot" and isinstance(batch[1], Mapping):
                    self._restart(batch[1], log=False)
                    continue
                if batch[0] != "entries" or len(batch) != 3 or not isinstance(batch[2], list):
                    raise StateFormatError(f"a malformed fleet batch: {batch!r:.80}")
                try:
                    _stream_id(batch[1])
                    checked: list[tuple[str, FleetEvent | None, str | None]] = [
                        (str(entry_id), decode(fields, names), None)
                        for entry_id, fields in batch[2]
                    ]
                except (InvalidDataError, ValueError, TypeError) as exc:
                    raise StateFormatError(f"a fleet batch does not read: {exc}") from None
                self._incorporate(checked, log=False)
                if later(batch[1], self._position):
                    self._position = batch[1]

    def checkpoint_ready(self) -> bool:
        """Whether a checkpoint now holds a short tail (else the ledger waits, see the module)."""
        with self._lock:
            return len(self._tail) <= TAIL_IN_CHECKPOINT

    def _incorporate(
        self, checked: Sequence[tuple[str, FleetEvent | None, str | None]], *, log: bool
    ) -> Applied:
        """Apply checked entries in order (holding ``self._lock``)."""
        problems: list[str] = []
        events: list[FleetEvent] = []
        logged: list[list[Any]] = []
        start = self._position
        rebuild = False
        for entry_id, event, problem in checked:
            if not entry_id or not later(entry_id, self._position):
                if problem is not None and not entry_id:
                    problems.append(problem)
                continue
            self._position = entry_id
            if event is None:
                problems.append(problem or f"entry {entry_id}: refused")
                continue
            last = self._seen.get(event.robot, 0)
            if event.seq <= last:
                continue  # applied before (a re-sent copy)
            if event.seq > last + MAX_SEQ_STEP:
                problems.append(
                    f"entry {entry_id}: seq {event.seq} of {event.robot[:60]!r} jumps more than "
                    f"{MAX_SEQ_STEP} past its last ({last})"
                )
                continue
            if event.kind == "decision" and not self._cold:
                self._seen[event.robot] = event.seq  # a pull of a cold start we do not share
                continue
            try:
                _take(self._fleet, event)
            except InvalidArgumentError as exc:  # the policy refused it: nothing changed
                problems.append(f"entry {entry_id}: {exc}")
                continue
            self._seen[event.robot] = event.seq
            self._applied += 1
            events.append(event)
            if log:
                logged.append([entry_id, encode(event)])
            if event.robot == self.source:
                self._remember([e for e in self._tail if e.seq <= event.seq])
                self._tail = [e for e in self._tail if e.seq > event.seq]
            elif self._tail:
                rebuild = True  # another robot's entry lands before ours
            else:
                _take(self._live, event)
        if rebuild:
            self._rebuild_live()
        if log and self._position != start:
            self._unlogged.append(["entries", self._position, logged])
        return Applied(events, problems)

    def _remember(self, echoed: list[FleetEvent]) -> None:
        """Keep our own echoed entries of the last RESEND_SECONDS, to send again after a restart."""
        if not echoed:
            return
        recent = self._recent + echoed
        newest = max(event.time for event in recent)
        recent = [e for e in recent if e.time >= newest - RESEND_SECONDS]
        self._recent = recent[-_MAX_RECENT:]

    def restart_from(self, snapshot: Mapping[str, Any]) -> None:
        """Take a fleet snapshot (``snapshot()`` of a robot that has read further) as the fold.

        Used when the stream was trimmed past this robot's position. This
        robot's own entries that the snapshot already covers leave the tail.
        """
        with self._lock:
            self._restart(snapshot, log=False)

    def _restart(self, snapshot: Mapping[str, Any], *, log: bool) -> None:
        fleet, seen, position = _read_snapshot(snapshot, self._live)
        if not later(position, self._position):
            return
        self._fleet, self._seen, self._position = fleet, seen, position
        covered = seen.get(self.source, 0)
        self._tail = [e for e in self._tail if e.seq > covered]
        self._rebuild_live()
        if log:
            self._unlogged.append(["snapshot", json.loads(json.dumps(dict(snapshot)))])

    def origin(self) -> dict[str, Any]:
        """The shared policy as the fleet started it (the fold of no entries)."""
        return _fresh_draws(json.loads(json.dumps(self._origin)))

    def snapshot(self) -> dict[str, Any]:
        """The fold of the stream so far, for robots that join later (JSON-ready)."""
        with self._lock:
            return {
                "position": self._position,
                "seen": dict(self._seen),
                "policy": self._fleet.to_dict(),
            }

    def _rebuild_live(self) -> None:
        from ..policies import policy_from_dict

        stored = _fresh_draws(self._fleet.to_dict())
        _copy_rngs(self._live.to_dict(), stored)
        live: PersistentPolicy = policy_from_dict(stored)
        for event in self._tail:
            _take(live, event)
        self._live = live

    # -- stored form ---------------------------------------------------------

    def config(self) -> dict[str, Any]:
        """What defines this policy (the robot and the shared policy's configuration)."""
        return {
            "robot_id": self._robot,
            "policy": self._live.name,
            "policy_config": self._live.config(),
        }

    def to_dict(self) -> dict[str, Any]:
        """The whole fleet policy as a JSON-ready dict (see the module docstring)."""
        with self._lock:
            return {
                "format": _FORMAT,
                "version": _VERSION,
                "policy": self.name,
                "config": self.config(),
                "state": {
                    "incarnation": self._incarnation,
                    "origin": self._origin,
                    "live": self._live.to_dict(),
                    "fleet": self._fleet.to_dict(),
                    "seq": self._seq,
                    "seen": dict(self._seen),
                    "position": self._position,
                    "applied": self._applied,
                    "tail": [encode(event) for event in self._tail],
                    "recent": [encode(event) for event in self._recent],
                },
            }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FleetPolicy:
        """Rebuild a fleet policy from :meth:`to_dict`; it continues exactly."""
        from ..policies import policy_from_dict

        if not isinstance(data, Mapping) or data.get("policy") != cls.name:
            raise StateFormatError("not a stored FleetPolicy")
        config, state = data.get("config"), data.get("state")
        if not isinstance(config, Mapping) or not isinstance(state, Mapping):
            raise StateFormatError("stored FleetPolicy lacks its 'config' or 'state' mapping")
        live = policy_from_dict(state.get("live"))
        robot = config.get("robot_id")
        if not isinstance(robot, str):
            raise StateFormatError(f"stored robot_id must be text, got {robot!r}")
        policy = cls(live, robot_id=robot, reseed=False)
        incarnation = state.get("incarnation")
        if not isinstance(incarnation, str) or not 0 < len(incarnation) <= 32:
            raise StateFormatError(f"stored incarnation must be short text, got {incarnation!r}")
        policy._incarnation = incarnation
        origin = state.get("origin")
        try:
            policy_from_dict(origin)
        except StateFormatError as exc:
            raise StateFormatError(f"stored origin: {exc}") from exc
        assert isinstance(origin, Mapping)
        policy._origin = _fresh_draws(json.loads(json.dumps(origin)))
        fleet, seen, position = _read_snapshot(
            {
                "policy": state.get("fleet"),
                "seen": state.get("seen"),
                "position": state.get("position"),
            },
            live,
        )
        policy._fleet, policy._seen, policy._position = fleet, seen, position
        seq, applied = state.get("seq"), state.get("applied")
        for key, value in (("seq", seq), ("applied", applied)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise StateFormatError(f"stored {key} must be a whole number >= 0, got {value!r}")
        policy._seq, policy._applied = int(seq), int(applied)  # type: ignore[arg-type]
        names = [a.name for a in live.arms]
        for field in ("tail", "recent"):
            stored = state.get(field, [])
            if not isinstance(stored, list):
                raise StateFormatError(f"stored {field} must be a list")
            try:
                events = [decode(fields, names) for fields in stored]
            except InvalidDataError as exc:
                raise StateFormatError(f"stored {field}: {exc}") from exc
            if any(e.robot != policy.source or e.seq > policy._seq for e in events):
                raise StateFormatError(f"stored {field} holds events that are not this robot's")
            setattr(policy, f"_{field}", events)
        return policy


def _take(policy: PersistentPolicy, event: FleetEvent) -> None:
    """Apply one fleet entry to ``policy``: a reward updates it, a cold-start pull is counted."""
    if event.kind == "decision":
        note = getattr(policy, "note_pull", None)
        if callable(note):
            note(event.arm)
        return
    assert event.value is not None
    policy.update(event.arm, event.value, context=event.context, timestamp=event.time)


def _nested_states(stored: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The ``state`` dicts of a stored policy and of the policies it wraps, outermost first."""
    found = []
    current: Any = stored
    while isinstance(current, Mapping) and isinstance(current.get("state"), dict):
        found.append(current["state"])
        current = current["state"].get("policy")
    return found


def _copy_rngs(source: Mapping[str, Any], target: Mapping[str, Any]) -> None:
    """Give ``target`` (a stored policy) the random generators of ``source``, level by level."""
    for src, dst in zip(_nested_states(source), _nested_states(target), strict=False):
        if "rng" in src:
            dst["rng"] = src["rng"]


def _robot_rngs(stored: dict[str, Any], robot_id: str) -> dict[str, Any]:
    """``stored`` with each random generator derived from its own state and ``robot_id``."""
    import numpy as np

    from ..policies._base import rng_to_dict

    stored = dict(json.loads(json.dumps(stored)))
    robot = hashlib.sha256(robot_id.encode("utf-8")).digest()
    for state in _nested_states(stored):
        if isinstance(state.get("rng"), Mapping):
            own = hashlib.sha256(json.dumps(state["rng"], sort_keys=True).encode()).digest()
            words = [
                int.from_bytes(part[i : i + 4], "little")
                for part in (own, robot)
                for i in range(0, 32, 4)
            ]
            rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(words)))
            state["rng"] = rng_to_dict(rng)
    return stored


def _fresh_draws(stored: dict[str, Any]) -> dict[str, Any]:
    """``stored`` without pre-drawn variates, so no draw is ever used twice."""
    state = stored.get("state", {})
    if isinstance(state.get("blocks"), list):
        state["blocks"] = [[] for _ in state["blocks"]]
    if isinstance(state.get("block_size"), list):
        state["block_size"] = [1 for _ in state["block_size"]]
    return stored


def _read_snapshot(
    snapshot: Mapping[str, Any], like: PersistentPolicy
) -> tuple[PersistentPolicy, dict[str, int], str]:
    from ..policies import policy_from_dict

    if not isinstance(snapshot, Mapping):
        raise StateFormatError("a fleet snapshot must be a mapping")
    try:
        fleet: PersistentPolicy = policy_from_dict(_fresh_draws(dict(snapshot["policy"])))
    except (KeyError, TypeError) as exc:
        raise StateFormatError(f"a fleet snapshot lacks its policy: {exc}") from exc
    if fleet.name != like.name or fleet.config() != like.config():
        raise StateFormatError("the fleet snapshot is of a differently configured policy")
    seen = snapshot.get("seen")
    if not isinstance(seen, Mapping) or not all(
        isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) and v >= 1
        for k, v in seen.items()
    ):
        raise StateFormatError(f"a fleet snapshot's 'seen' is malformed: {seen!r}"[:200])
    position = snapshot.get("position")
    try:
        _stream_id(position)
    except ValueError as exc:
        raise StateFormatError(f"a fleet snapshot's position: {exc}") from exc
    assert isinstance(position, str)
    return fleet, dict(seen), position
