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

The whole of it (both copies, the tail, the stream position and the
per-robot counters) is the policy's stored form, so the ledger's checkpoint
with every decision records which fleet events the robot had applied, and a
restarted robot resumes from its own files exactly, then reads the stream on
from there.
"""

from __future__ import annotations

import json
import secrets
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from datetime import datetime
from typing import Any, ClassVar, Final

import attrs

from ..arms import Arm
from ..beta import Beta
from ..errors import InvalidArgumentError, StateFormatError
from ..policies._registry import PolicyTags, Registered
from ..protocols import BayesianPolicy, Context, PersistentPolicy
from .events import MAX_ENTRY_BYTES, FleetEvent, FleetEventError, decode, encode

__all__ = ["Applied", "FleetPolicy"]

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
        raise ValueError(f"a stream id is text, got {text!r}")
    ms, _, seq = text.partition("-")
    if not ms.isdigit() or not seq.isdigit():
        raise ValueError(f"bad stream id {text!r}")
    return int(ms), int(seq)


def later(a: str, b: str) -> bool:
    """Whether stream id ``a`` comes after ``b``."""
    return _stream_id(a) > _stream_id(b)


class FleetPolicy(Registered):
    """The shared policy of one robot of a fleet (see the module docstring).

    Parameters
    ----------
    policy : PersistentPolicy
        The policy every robot of the fleet runs, configured alike. Its
        stored form must keep its random generator under ``state["rng"]``
        (every speechbandit policy does).
    robot_id : str
        This robot's name in the fleet.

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
    #: The fleet changes the posterior between decisions, outside the robot's ledger:
    #: the ledger checkpoints this policy with every decision instead of replaying them.
    checkpoint_every: ClassVar[int] = 1

    def __init__(self, policy: PersistentPolicy, *, robot_id: str) -> None:
        if not isinstance(policy, PersistentPolicy) or isinstance(policy, FleetPolicy):
            raise InvalidArgumentError(
                f"FleetPolicy wraps a storable policy (not another FleetPolicy), got {policy!r}"
            )
        if not isinstance(robot_id, str) or not robot_id.strip() or len(robot_id) > 128:
            raise InvalidArgumentError(f"robot_id must be a non-empty string, got {robot_id!r}")
        from ..policies import policy_from_dict

        stored = policy.to_dict()
        if "rng" not in stored.get("state", {}):
            raise InvalidArgumentError(
                f"{type(policy).__name__} keeps no random generator in its stored form"
            )
        self._robot = robot_id
        self._incarnation = secrets.token_hex(8)
        self._live: PersistentPolicy = policy
        self._origin = _fresh_draws(stored)
        self._fleet: PersistentPolicy = policy_from_dict(self._origin)
        self._seq = 0
        self._seen: dict[str, int] = {}
        self._position = "0-0"
        self._tail: list[FleetEvent] = []
        self._applied = 0
        self._lock = threading.RLock()
        self._listeners: list[Callable[[], None]] = []

    def listen(self, callback: Callable[[], None]) -> None:
        """Call ``callback`` (no arguments, quickly) after each reward this robot learns."""
        self._listeners.append(callback)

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

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """The live policy's choice."""
        with self._lock:
            return self._live.select(context, allowed=allowed)

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The live policy's propensities, by arm name."""
        with self._lock:
            return self._live.propensities(context, allowed=allowed)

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
            shared = dict(context) if isinstance(context, Mapping) else {}
            event = FleetEvent(self.source, self._seq + 1, "reward", str(name), when, 0.0, shared)
            # Checked before anything changes; a value's repr adds at most 24 bytes.
            if len(json.dumps(encode(event))) + 24 > MAX_ENTRY_BYTES:
                raise InvalidArgumentError(
                    f"the decision's context is too large to share with the fleet "
                    f"(entries are at most {MAX_ENTRY_BYTES} bytes)"
                )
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
        """This robot's rewards not yet read back from the stream, oldest first."""
        with self._lock:
            return list(self._tail)

    def seen(self) -> dict[str, int]:
        """For each robot identity, the last of its sequence numbers applied."""
        with self._lock:
            return dict(self._seen)

    def apply(self, entries: Sequence[tuple[str, Mapping[Any, Any]]]) -> Applied:
        """Apply stream entries ``(id, fields)`` in order: what was applied, what was refused.

        An entry that does not decode (:func:`~speechbandit.fleet.events.decode`)
        is skipped, never applied; so is one already applied (by identity) or
        one at or before :attr:`position`.
        """
        problems: list[str] = []
        events: list[FleetEvent] = []
        names = [arm.name for arm in self.arms]
        with self._lock:
            rebuild = False
            for entry_id, fields in entries:
                try:
                    if not later(entry_id, self._position):
                        continue
                except ValueError as exc:
                    problems.append(f"entry {str(entry_id)[:40]!r}: {exc}")
                    continue
                self._position = entry_id
                try:
                    event = decode(fields, names)
                except FleetEventError as exc:
                    problems.append(f"entry {entry_id}: {exc}")
                    continue
                if event.kind != "reward" or event.seq <= self._seen.get(event.robot, 0):
                    continue
                assert event.value is not None
                try:
                    self._fleet.update(
                        event.arm, event.value, context=event.context, timestamp=event.time
                    )
                except InvalidArgumentError as exc:  # the policy refused it: nothing changed
                    problems.append(f"entry {entry_id}: {exc}")
                    continue
                self._seen[event.robot] = event.seq
                self._applied += 1
                events.append(event)
                if event.robot == self.source:
                    self._tail = [e for e in self._tail if e.seq > event.seq]
                elif self._tail:
                    rebuild = True  # another robot's reward lands before ours
                else:
                    self._live.update(
                        event.arm, event.value, context=event.context, timestamp=event.time
                    )
            if rebuild:
                self._rebuild_live()
        return Applied(events, problems)

    def restart_from(self, snapshot: Mapping[str, Any]) -> None:
        """Take a fleet snapshot (``snapshot()`` of a robot that has read further) as the fold.

        Used when the stream was trimmed past this robot's position. This
        robot's own rewards that the snapshot already covers leave the tail.
        """
        fleet, seen, position = _read_snapshot(snapshot, self._live)
        with self._lock:
            if not later(position, self._position):
                return
            self._fleet, self._seen, self._position = fleet, seen, position
            covered = seen.get(self.source, 0)
            self._tail = [e for e in self._tail if e.seq > covered]
            self._rebuild_live()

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
        stored["state"]["rng"] = self._live.to_dict()["state"]["rng"]
        live: PersistentPolicy = policy_from_dict(stored)
        for event in self._tail:
            assert event.value is not None
            live.update(event.arm, event.value, context=event.context, timestamp=event.time)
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
        policy = cls(live, robot_id=robot)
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
        tail = state.get("tail")
        if not isinstance(tail, list):
            raise StateFormatError("stored tail must be a list")
        try:
            policy._tail = [decode(fields, [a.name for a in live.arms]) for fields in tail]
        except FleetEventError as exc:
            raise StateFormatError(f"stored tail: {exc}") from exc
        if any(e.robot != policy.source or e.seq > policy._seq for e in policy._tail):
            raise StateFormatError("stored tail holds events that are not this robot's")
        return policy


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
