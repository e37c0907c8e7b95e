"""The Learner: a policy whose every decision and reward is a durable event."""

from __future__ import annotations

import contextlib
import functools
import inspect
import json
import math
import numbers
import os
import socket
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from datetime import UTC, datetime, timedelta
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal, TypeVar, cast

from ..arms import Arm, arm_from_dict, arm_to_dict
from ..beta import Beta
from ..errors import (
    InvalidArgumentError,
    InvalidRewardError,
    SpeechBanditError,
    StateFormatError,
    UnknownArmError,
)
from ..policies import ColdStart, policy_from_dict
from ..policies._base import check_reward
from ..protocols import NO_REWARD, BayesianPolicy, Context, NoReward, PersistentPolicy
from .decision import Decision, Reward
from .errors import (
    ConflictingRewardError,
    CorruptStoreError,
    ExpiredDecisionError,
    LedgerClosedError,
    PolicyMismatchError,
    ReadOnlyError,
    UnknownDecisionError,
)
from .events import FORMAT, VERSION
from .ids import DecisionIds
from .snapshot import RewardRecord
from .store import EventStore, open_store

__all__ = ["RESERVED_COLUMNS", "Learner", "TimeoutOutcome"]

TimeoutOutcome = Literal["no_reward", "failure"]

#: Interaction-table columns that no reward signal may be named after.
RESERVED_COLUMNS: Final = frozenset(
    {"timestamp", "decision_id", "robot_id", "arm", "phase", "condition", "expired", "propensity"}
)

_DEFAULT_SIGNAL: Final = "R_u"


def _check_signal(signal: object) -> str:
    if not isinstance(signal, str) or not signal.strip():
        raise InvalidArgumentError(f"a reward signal must be a non-empty string, got {signal!r}")
    if signal in RESERVED_COLUMNS:
        raise InvalidArgumentError(
            f"{signal!r} cannot name a reward signal: it is an interaction-table column"
        )
    return signal


def _check_timeout(timeout: object) -> float | None:
    """Seconds, or None for ``math.inf`` (never)."""
    if isinstance(timeout, timedelta):
        timeout = timeout.total_seconds()
    if isinstance(timeout, bool) or not isinstance(timeout, numbers.Real):
        raise InvalidArgumentError(
            f"reward_timeout must be seconds, a timedelta or math.inf, got {timeout!r}"
        )
    seconds = float(timeout)
    if math.isnan(seconds) or seconds <= 0:
        raise InvalidArgumentError(f"reward_timeout must be > 0 seconds, got {timeout!r}")
    return None if math.isinf(seconds) else seconds


def _json_ready(value: object, what: str) -> Any:
    """A deep copy of ``value`` via JSON, or InvalidArgumentError if it is not JSON-ready."""

    def check_keys(item: object) -> None:
        if isinstance(item, Mapping):
            for key, inner in item.items():
                if not isinstance(key, str):
                    raise InvalidArgumentError(f"{what} keys must be strings, got {key!r}")
                check_keys(inner)
        elif isinstance(item, (list, tuple)):
            for inner in item:
                check_keys(inner)

    check_keys(value)
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{what} must be JSON-ready (finite numbers): {exc}") from None


def _takes_timestamp(policy: object) -> bool:
    """Whether ``policy.update`` (and that of every policy it wraps) accepts ``timestamp=``."""
    current: object = policy
    while True:
        try:
            parameters = inspect.signature(current.update).parameters  # type: ignore[attr-defined]
        except (AttributeError, TypeError, ValueError):
            return False
        if "timestamp" not in parameters:
            return False
        inner = getattr(current, "policy", None)
        if inner is None or not hasattr(inner, "update"):
            return True
        current = inner


_Method = TypeVar("_Method", bound=Callable[..., Any])


def _locked(method: _Method) -> _Method:
    """Run ``method`` holding the learner's lock: one call at a time across threads."""

    @functools.wraps(method)
    def locked(self: Learner, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            return method(self, *args, **kwargs)

    return cast(_Method, locked)


def _utc(seconds: float) -> datetime:
    return datetime.fromtimestamp(seconds, UTC)


class Learner:
    """A policy behind a decision ledger: decide, reward later, never lose either.

    Every decision gets an id, its propensity and a snapshot of the
    posteriors, and is written to an append-only event log before
    :meth:`decide` returns; rewards are joined to it by id whenever they come,
    under any number of reward signals. Only the ``learn_from`` signal
    updates the policy; the others are stored beside it. On opening, the
    state is rebuilt from the log: the latest policy checkpoint (written with
    every decision) plus the learning rewards logged after it, applied in log
    order with their logged times, so the rebuilt policy is exactly the one
    the last process had, random generator included.

    Make one with :meth:`open`. Its methods may be called from several
    threads (a robot loop and a reward console, say): each call holds the
    learner's lock. One process at a time may open a store for writing, and
    any number read-only.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "sota.db"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=3)) as learner:
    ...     decision = learner.decide({"visitors": 2})
    ...     learner.reward(decision.id, 1.0, source="observers")
    ...     learner.reward(decision.id, 6, signal="rating", source="tablet")
    True
    True
    >>> with Learner.open(path) as learner:  # the next day: the policy comes from the store
    ...     learner.posterior(decision.arm), learner.decision(decision.id).rewards["rating"].value
    (Beta(alpha=2.0, beta=1.0), 6.0)
    """

    def __init__(
        self,
        store: EventStore,
        *,
        robot_id: str,
        clock: Callable[[], float],
    ) -> None:
        self._store: EventStore | None = store
        self._robot = robot_id
        self._clock = clock
        self._policy: PersistentPolicy | None = None
        self._timestamps = False
        self._config: dict[str, Any] = {}
        self._learn_from = _DEFAULT_SIGNAL
        self._timeout: float | None = None
        self._outcome: TimeoutOutcome = "no_reward"
        self._decisions: dict[str, int] = {}
        self._pending: dict[str, tuple[str, float, str]] = {}
        self._expired: dict[str, str] = {}
        self._rewards: dict[str, dict[str, RewardRecord]] = {}
        self._signals: set[str] = set()
        self._ids = DecisionIds()
        self._last_time = -math.inf
        self._lock = threading.RLock()
        self._attached: list[Any] = []

    def _attach(self, closable: Any) -> None:
        """Close ``closable`` (a fleet sync, say) before the store when the learner closes."""
        self._attached.append(closable)

    # -- opening ------------------------------------------------------------

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        policy: PersistentPolicy | None = None,
        *,
        learn_from: str | None = None,
        reward_timeout: float | timedelta | None = None,
        timeout_outcome: TimeoutOutcome | None = None,
        robot_id: str | None = None,
        readonly: bool = False,
        replace_policy: bool = False,
        clock: Callable[[], float] | None = None,
        fleet: str | None = None,
        fleet_name: str | None = None,
    ) -> Learner:
        """Create the store at ``path``, or resume the one there.

        Parameters
        ----------
        path : str or path
            ``*.db`` for SQLite (WAL, ``synchronous=FULL``) or ``*.jsonl``
            for JSON Lines.
        policy : PersistentPolicy, optional
            Needed to create a store. When resuming it may be omitted (the
            stored policy is rebuilt); if given, its name and ``config()``
            must match the stored policy's, which is then used, state and all,
            unless ``replace_policy`` is true.
        learn_from : str, optional
            The reward signal that updates the policy (``"R_u"`` for a new
            store; when resuming, the stored one unless given).
        reward_timeout : float, timedelta or None
            Seconds after which a decision with no learning reward is closed
            (an ``expiry`` event). None keeps the stored setting (never, for a
            new store); ``math.inf`` turns a stored timeout off.
        timeout_outcome : {"no_reward", "failure"}, optional
            What closing means: missing data (no update, the default) or a
            failure (the policy is updated with reward 0).
        robot_id : str, optional
            Written into every event; defaults to ``"<hostname>:<pid>"``.
        readonly : bool
            Read the store (while another process writes it, say); every
            write is refused and no decision is expired.
        replace_policy : bool
            Let ``policy`` replace a differently configured stored policy from
            now on (a ``config`` event; the log keeps everything before it).
        clock : callable, optional
            Returns the time in seconds since the epoch; :func:`time.time` by
            default.
        fleet, fleet_name : str, optional
            Share what the policy learns with the other robots of a fleet:
            ``fleet`` is the Redis URL (``redis://127.0.0.1:6379/0``, no
            credentials in it), ``fleet_name`` the fleet; ``robot_id`` is then
            required. See :mod:`speechbandit.fleet` (extra ``fleet``).

        Raises
        ------
        StoreLockedError
            Another learner has the store open for writing.
        PolicyMismatchError
            ``policy`` is not configured like the stored one.
        CorruptStoreError
            The store cannot be read; the message names the line or event.
        """
        if fleet is not None or fleet_name is not None:
            if fleet is None or fleet_name is None or robot_id is None:
                raise InvalidArgumentError(
                    "a fleet member needs fleet=, fleet_name= and robot_id= together"
                )
            from ..fleet import open_learner

            learner: Learner = open_learner(
                path,
                policy,
                fleet=fleet,
                fleet_name=fleet_name,
                robot_id=robot_id,
                learn_from=learn_from,
                reward_timeout=reward_timeout,
                timeout_outcome=timeout_outcome,
                readonly=readonly,
                replace_policy=replace_policy,
                clock=clock,
            )
            return learner
        return cls._open(
            path,
            policy,
            learn_from=learn_from,
            reward_timeout=reward_timeout,
            timeout_outcome=timeout_outcome,
            robot_id=robot_id,
            readonly=readonly,
            replace_policy=replace_policy,
            clock=clock,
        )

    @classmethod
    def _open(
        cls,
        path: str | os.PathLike[str],
        policy: PersistentPolicy | None = None,
        *,
        learn_from: str | None = None,
        reward_timeout: float | timedelta | None = None,
        timeout_outcome: TimeoutOutcome | None = None,
        robot_id: str | None = None,
        readonly: bool = False,
        replace_policy: bool = False,
        clock: Callable[[], float] | None = None,
    ) -> Learner:
        options = _check_open_arguments(
            policy, learn_from, reward_timeout, timeout_outcome, robot_id, clock
        )
        if policy is None and not readonly and not os.path.exists(path):
            # Refuse before open_store creates an empty store (and its lock) there.
            raise InvalidArgumentError(f"{path} holds no ledger yet: pass policy= to create one")
        store = open_store(path, readonly=bool(readonly))
        learner = cls(
            store,
            robot_id=robot_id if robot_id is not None else f"{socket.gethostname()}:{os.getpid()}",
            clock=clock if clock is not None else time.time,
        )
        try:
            learner._rebuild()
            learner._settle(policy, options, replace_policy=bool(replace_policy))
        except BaseException:
            store.close()
            learner._store = None
            raise
        return learner

    def _rebuild(self) -> None:
        """Rebuild from the log: the index of decisions, the options, and the policy."""
        store = self._live()
        snapshot = store.snapshot()
        if snapshot.config is None:
            return
        assert snapshot.checkpoint is not None
        seq, state = snapshot.checkpoint
        try:
            policy = policy_from_dict(state)
        except StateFormatError as exc:
            raise CorruptStoreError(f"{store.where(seq)}: bad checkpoint: {exc}") from exc
        self._use_policy(policy)
        self._apply_options(snapshot.config)
        self._decisions = snapshot.decisions
        self._pending = snapshot.pending
        self._expired = snapshot.expired
        self._rewards = snapshot.rewards
        self._signals = set(snapshot.signals)
        if self._decisions:
            self._ids = DecisionIds(after=next(reversed(self._decisions)))
        for arm_name, reward, at in snapshot.tail:
            self._update(arm_name, reward, at)

    def _settle(
        self, policy: PersistentPolicy | None, options: dict[str, Any], *, replace_policy: bool
    ) -> None:
        """Create the store, or check the given policy and options against it."""
        store = self._live()
        if self._policy is None:
            if store.readonly:
                raise InvalidArgumentError(f"{store.path} holds no ledger yet")
            if policy is None:
                raise InvalidArgumentError(
                    f"{store.path} holds no ledger yet: pass policy= to create one"
                )
            settings = {
                "learn_from": _DEFAULT_SIGNAL,
                "reward_timeout": None,
                "timeout_outcome": "no_reward",
            }
            settings.update(options)
            self._use_policy(policy)
            self._apply_options(settings)
            self._write([self._config_event("created", checkpoint=True)])
            return
        if policy is not None:
            stored = (self._policy.name, self._policy_config())
            given = (policy.name, _json_ready(policy.config(), "the policy configuration"))
            if given != stored:
                if not replace_policy:
                    raise PolicyMismatchError(_mismatch(store.path, stored, given))
                if store.readonly:
                    raise ReadOnlyError(
                        f"{store.path} is open read-only: cannot replace its policy"
                    )
                self._use_policy(policy)
                self._apply_options({**self._settings(), **options})
                self._write([self._config_event("replaced", checkpoint=True)])
        changed = {k: v for k, v in options.items() if self._settings()[k] != v}
        if changed:
            if store.readonly:
                raise ReadOnlyError(
                    f"{store.path} is open read-only: cannot change {', '.join(sorted(changed))}"
                )
            self._apply_options({**self._settings(), **changed})
            self._write([self._config_event("options", checkpoint=False)])
        if not store.readonly:
            self._sweep(self._now())

    def _use_policy(self, policy: PersistentPolicy) -> None:
        self._policy = policy
        self._timestamps = _takes_timestamp(policy)
        self._config = _json_ready(policy.config(), "the policy configuration")

    def _policy_config(self) -> dict[str, Any]:
        return self._config

    def _settings(self) -> dict[str, Any]:
        return {
            "learn_from": self._learn_from,
            "reward_timeout": self._timeout,
            "timeout_outcome": self._outcome,
        }

    def _apply_options(self, settings: Mapping[str, Any]) -> None:
        self._learn_from = settings["learn_from"]
        self._timeout = settings["reward_timeout"]
        self._outcome = settings["timeout_outcome"]

    def _config_event(self, reason: str, *, checkpoint: bool) -> dict[str, Any]:
        policy = self._require_policy()
        event = {
            "v": VERSION,
            "type": "config",
            "time": self._now(),
            "robot": self._robot,
            "format": FORMAT,
            "reason": reason,
            "policy": policy.name,
            "policy_config": self._config,
            **self._settings(),
        }
        if checkpoint:
            event["checkpoint"] = policy.to_dict()
        return event

    # -- plumbing -----------------------------------------------------------

    def _live(self) -> EventStore:
        if self._store is None:
            raise LedgerClosedError("the learner is closed")
        return self._store

    def _require_policy(self) -> PersistentPolicy:
        if self._policy is None:
            raise LedgerClosedError("the learner has no policy (its store holds no ledger)")
        return self._policy

    def _writable(self) -> EventStore:
        store = self._live()
        if store.readonly:
            raise ReadOnlyError(f"{store.path} was opened read-only")
        return store

    def _write(self, events: list[dict[str, Any]]) -> list[int]:
        store = self._writable()
        try:
            return store.append(events)
        except BaseException:
            # The policy may be ahead of the log now: stop, so only a reopen
            # (which rebuilds from what is durable) can continue.
            with contextlib.suppress(OSError):
                self.close()
            raise

    def _now(self) -> float:
        now = self._clock()
        if isinstance(now, bool) or not isinstance(now, numbers.Real) or not math.isfinite(now):
            raise InvalidArgumentError(f"the clock must return finite seconds, got {now!r}")
        # Log times never go back, so timeouts and half-life decay see a monotone clock.
        self._last_time = max(self._last_time, float(now))
        return self._last_time

    def _update(self, arm: str, reward: float, at: float) -> None:
        policy = self._require_policy()
        if self._timestamps:
            policy.update(arm, reward, timestamp=at)
        else:
            policy.update(arm, reward)

    def _has_arm(self, name: str) -> bool:
        return any(arm.name == name for arm in self._require_policy().arms)

    def _sweep(self, now: float) -> None:
        """Close the pending decisions older than ``reward_timeout``."""
        if self._timeout is None or not self._pending:
            return
        deadline = now - self._timeout
        due = []
        for did, (_, decided, _) in self._pending.items():
            if decided > deadline:
                break
            due.append(did)
        if not due:
            return
        failure = self._outcome == "failure"
        events = []
        for did in due:
            arm = self._pending[did][0]
            events.append(
                {
                    "v": VERSION,
                    "type": "expiry",
                    "time": now,
                    "robot": self._robot,
                    "id": did,
                    "arm": arm,
                    "outcome": self._outcome,
                    "value": 0.0 if failure else None,
                    "learn": failure and self._has_arm(arm),
                }
            )
        self._write(events)
        for did, event in zip(due, events, strict=True):
            arm, _, _ = self._pending.pop(did)
            self._expired[did] = self._outcome
            if event["learn"]:
                self._update(arm, 0.0, now)

    # -- deciding and rewarding ------------------------------------------------

    @_locked
    def decide(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Decision:
        """Choose an arm, log the decision durably, and return it.

        Parameters
        ----------
        context : mapping, optional
            JSON-ready facts about the situation (string keys, finite
            numbers); stored with the decision and exported as columns.
        allowed : iterable of arms or arm names, optional
            Restrict this choice to some arms.
        """
        self._writable()
        policy = self._require_policy()
        now = self._now()
        self._sweep(now)
        if context is not None and not isinstance(context, Mapping):
            raise InvalidArgumentError(f"context must be a mapping or None, got {context!r}")
        ctx: dict[str, Any] = {} if context is None else _json_ready(context, "context")
        if allowed is not None and not isinstance(allowed, (str, bytes)):
            allowed = list(allowed)
        is_cold_start = getattr(policy, "is_cold_start", None)
        cold = bool(is_cold_start(allowed)) if callable(is_cold_start) else False
        propensities = policy.propensities(ctx, allowed=allowed)
        posteriors = self.posteriors()
        arm = policy.select(ctx, allowed=allowed)
        did = self._ids.next(now)
        shares = {name: float(p) for name, p in propensities.items()}
        event = {
            "v": VERSION,
            "type": "decision",
            "time": now,
            "robot": self._robot,
            "id": did,
            "arm": arm.name,
            "arm_spec": arm_to_dict(arm),
            "context": ctx,
            "propensity": shares[arm.name],
            "propensities": shares,
            "policy": policy.name,
            "policy_config": self._config,
            "posteriors": {name: [b.alpha, b.beta] for name, b in posteriors.items()},
            "cold_start": cold,
            "learn_from": self._learn_from,
            "checkpoint": policy.to_dict(),
        }
        (seq,) = self._write([event])
        self._decisions[did] = seq
        self._pending[did] = (arm.name, now, self._learn_from)
        return Decision(
            id=did,
            timestamp=_utc(now),
            arm=arm,
            context=ctx,
            propensity=shares[arm.name],
            propensities=shares,
            policy=policy.name,
            policy_config=self._config,
            posteriors=posteriors,
            cold_start=cold,
            learn_from=self._learn_from,
            robot_id=self._robot,
        )

    @_locked
    def reward(
        self,
        decision_id: str,
        value: float | NoReward,
        *,
        signal: str | None = None,
        source: str | None = None,
    ) -> bool:
        """Join a reward to a decision, durably; only ``learn_from`` updates the policy.

        Parameters
        ----------
        decision_id : str
            The id of a decision in this store.
        value : float or NO_REWARD
            In [0, 1] for the ``learn_from`` signal; any finite number for
            the others (a raw 1-7 rating, say). :data:`speechbandit.NO_REWARD`
            (the visitor walked away without rating) closes the decision at
            once as missing data, as ``reward_timeout`` would, with no update;
            for another signal it stores nothing and returns False.
        signal : str, optional
            The reward definition (``"R_u"``, ``"R_c"``, ``"rating"``...);
            defaults to ``learn_from``.
        source : str, optional
            Who or what gave the reward (``"tablet"``, ``"observers"``).

        Returns
        -------
        bool
            True if stored; False if this exact value was already stored for
            this decision and signal (a duplicate delivery: nothing changes).

        Raises
        ------
        UnknownDecisionError, ExpiredDecisionError, ConflictingRewardError
            And :class:`InvalidRewardError` for a bad value; nothing changes.
        """
        self._writable()
        now = self._now()
        self._sweep(now)
        seq = self._decisions.get(decision_id) if isinstance(decision_id, str) else None
        if seq is None:
            raise UnknownDecisionError(f"no decision in {self.path} has id {decision_id!r}")
        name = self._learn_from if signal is None else _check_signal(signal)
        if source is not None and not isinstance(source, str):
            raise InvalidArgumentError(f"a reward source must be a string or None, got {source!r}")
        learning = name == self._learn_from
        if value is NO_REWARD:
            return self._close_without_reward(decision_id, learning, now)
        number = check_reward(value) if learning else _finite(value, name)
        expired = self._expired.get(decision_id)
        if expired is not None:
            raise ExpiredDecisionError(
                f"decision {decision_id} was closed as {expired!r} (no learning reward came); "
                f"it takes no more rewards ({name}={number!r} refused)"
            )
        stored = self._rewards.get(decision_id)
        earlier = None if stored is None else stored.get(name)
        if earlier is not None:
            if earlier[0] == number:
                return False
            raise ConflictingRewardError(
                f"decision {decision_id} already has {name}={earlier[0]!r} "
                f"(from {earlier[1] or 'an unnamed source'} at {_utc(earlier[2]).isoformat()}); "
                f"refusing {number!r}"
            )
        waiting = self._pending.get(decision_id)
        arm = waiting[0] if waiting is not None else str(self._live().event(seq)["arm"])
        learn = learning and self._has_arm(arm)
        self._write(
            [
                {
                    "v": VERSION,
                    "type": "reward",
                    "time": now,
                    "robot": self._robot,
                    "id": decision_id,
                    "arm": arm,
                    "signal": name,
                    "value": number,
                    "source": source,
                    "learn": learn,
                }
            ]
        )
        record = (number, source, now)
        if stored is None:
            self._rewards[decision_id] = {name: record}
        else:
            stored[name] = record
        self._signals.add(name)
        if waiting is not None and (learn or waiting[2] == name):
            del self._pending[decision_id]
        if learn:
            self._update(arm, number, now)
        return True

    def _close_without_reward(self, decision_id: str, learning: bool, now: float) -> bool:
        """NO_REWARD for the learning signal: close the decision as missing data."""
        if not learning or decision_id in self._expired:
            return False
        learnt = (self._rewards.get(decision_id) or {}).get(self._learn_from)
        if learnt is not None:
            raise ConflictingRewardError(
                f"decision {decision_id} already has {self._learn_from}={learnt[0]!r}; "
                "refusing NO_REWARD"
            )
        waiting = self._pending.get(decision_id)
        if waiting is None:
            return False
        event = {
            "v": VERSION,
            "type": "expiry",
            "time": now,
            "robot": self._robot,
            "id": decision_id,
            "arm": waiting[0],
            "outcome": "no_reward",
            "value": None,
            "learn": False,
        }
        self._write([event])
        del self._pending[decision_id]
        self._expired[decision_id] = "no_reward"
        return True

    # -- arms ---------------------------------------------------------------

    @_locked
    def add_arm(self, arm: Arm, **options: Any) -> None:
        """Add an arm to the policy (``options`` go to its ``add_arm``, JSON-ready), logged."""
        self._writable()
        policy = self._require_policy()
        spec = arm_to_dict(arm)
        stored_options = _json_ready(options, "add_arm options")
        policy.add_arm(arm, **options)
        self._arm_event("add", arm.name, spec, stored_options)

    @_locked
    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm from the policy, logged; its pending decisions still take rewards."""
        self._writable()
        policy = self._require_policy()
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if not isinstance(name, str):
            raise UnknownArmError(f"{arm!r} is not an arm")
        try:
            target = next(a for a in policy.arms if a.name == name)
        except StopIteration:
            raise UnknownArmError(f"{name!r} is not an arm of the policy") from None
        policy.remove_arm(arm)
        self._arm_event("remove", name, arm_to_dict(target), {})

    def _arm_event(self, action: str, name: str, spec: dict[str, str], options: Any) -> None:
        policy = self._require_policy()
        self._config = _json_ready(policy.config(), "the policy configuration")
        self._write(
            [
                {
                    "v": VERSION,
                    "type": "arm",
                    "time": self._now(),
                    "robot": self._robot,
                    "action": action,
                    "arm": name,
                    "arm_spec": spec,
                    "options": options,
                    "checkpoint": policy.to_dict(),
                }
            ]
        )

    # -- reading ------------------------------------------------------------

    @property
    def policy(self) -> PersistentPolicy:
        """The live policy (change it only through the learner)."""
        return self._require_policy()

    @property
    def path(self) -> Path:
        """Where the store lives."""
        return self._live().path

    @property
    def readonly(self) -> bool:
        """Whether the learner was opened read-only."""
        return self._live().readonly

    @property
    def robot_id(self) -> str:
        """The id this learner writes into its events."""
        return self._robot

    @property
    def learn_from(self) -> str:
        """The reward signal that updates the policy."""
        return self._learn_from

    @property
    def reward_timeout(self) -> float | None:
        """Seconds before a decision without a learning reward is closed; None for never."""
        return self._timeout

    @property
    def timeout_outcome(self) -> TimeoutOutcome:
        """``"no_reward"`` or ``"failure"``."""
        return self._outcome

    @property
    def signals(self) -> tuple[str, ...]:
        """Every reward signal stored so far, sorted."""
        return tuple(sorted(self._signals))

    def __len__(self) -> int:
        """The number of decisions in the store."""
        return len(self._decisions)

    @_locked
    def decision_ids(self) -> list[str]:
        """Every decision id, in log order."""
        return list(self._decisions)

    @_locked
    def pending_ids(self) -> list[str]:
        """Ids of the decisions still waiting for their learning reward, oldest first."""
        if not self._live().readonly:
            self._sweep(self._now())
        return list(self._pending)

    @_locked
    def pending(self) -> list[Decision]:
        """The decisions still waiting for their learning reward, oldest first."""
        return [self.decision(did) for did in self.pending_ids()]

    @_locked
    def expired_ids(self) -> list[str]:
        """Ids of the decisions closed by ``reward_timeout``, in log order."""
        return list(self._expired)

    @_locked
    def decision(self, decision_id: str) -> Decision:
        """The decision ``decision_id`` as stored, rewards joined so far included."""
        seq = self._decisions.get(decision_id) if isinstance(decision_id, str) else None
        if seq is None:
            raise UnknownDecisionError(f"no decision in {self.path} has id {decision_id!r}")
        event = self._live().event(seq)
        try:
            return Decision(
                id=decision_id,
                timestamp=_utc(event["time"]),
                arm=arm_from_dict(event["arm_spec"]),
                context=event["context"],
                propensity=float(event["propensity"]),
                propensities=event["propensities"],
                policy=event["policy"],
                policy_config=event["policy_config"],
                posteriors={name: Beta(*pair) for name, pair in event["posteriors"].items()},
                cold_start=event["cold_start"],
                learn_from=event["learn_from"],
                robot_id=event["robot"],
                rewards={
                    signal: Reward(value, source, _utc(at))
                    for signal, (value, source, at) in self._rewards.get(decision_id, {}).items()
                },
                expired=self._expired.get(decision_id),
            )
        except (SpeechBanditError, TypeError, ValueError) as exc:
            raise CorruptStoreError(
                f"{self.path}: decision {decision_id} is malformed: {exc}"
            ) from exc

    @_locked
    def posterior(self, arm: Arm | str) -> Beta:
        """The policy's current posterior of ``arm``."""
        posterior = getattr(self._require_policy(), "posterior", None)
        if posterior is None:
            raise InvalidArgumentError(f"{self._require_policy().name} keeps no posterior")
        result: Beta = posterior(arm)
        return result

    @_locked
    def posteriors(self) -> dict[str, Beta]:
        """Every arm's posterior by name; empty for a policy without posteriors."""
        policy = self._require_policy()
        if isinstance(policy, ColdStart):
            policy = policy.policy
        return policy.posteriors() if isinstance(policy, BayesianPolicy) else {}

    @_locked
    def export_csv(self, path: str | os.PathLike[str]) -> int:
        """Write the interaction table (docs/interaction-table.md) to ``path``; the row count."""
        from .export import interaction_rows, write_csv

        return write_csv(interaction_rows(self._live()), path)

    # -- closing ------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called (or a write failed)."""
        return self._store is None

    @_locked
    def close(self) -> None:
        """Release the store (idempotent); every acknowledged call is already durable."""
        while self._attached:
            self._attached.pop().close()
        if self._store is not None:
            store, self._store = self._store, None
            store.close()

    def __enter__(self) -> Learner:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        value: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        where = "closed" if self._store is None else str(self._store.path)
        return f"Learner({where}, decisions={len(self._decisions)}, pending={len(self._pending)})"


def _finite(value: object, signal: str) -> float:
    if isinstance(value, bool):
        return float(value)
    if not isinstance(value, numbers.Real) or not math.isfinite(float(value)):
        raise InvalidRewardError(f"a {signal} reward must be a finite number, got {value!r}")
    return float(value)


def _check_open_arguments(
    policy: object,
    learn_from: object,
    reward_timeout: object,
    timeout_outcome: object,
    robot_id: object,
    clock: object,
) -> dict[str, Any]:
    """The options given (not None), checked."""
    if policy is not None and not isinstance(policy, PersistentPolicy):
        raise InvalidArgumentError(
            "the ledger needs a policy with name, config, to_dict, add_arm and remove_arm "
            f"(every speechbandit policy), got {policy!r}"
        )
    if robot_id is not None and (not isinstance(robot_id, str) or not robot_id.strip()):
        raise InvalidArgumentError(f"robot_id must be a non-empty string, got {robot_id!r}")
    if clock is not None and not callable(clock):
        raise InvalidArgumentError(f"clock must be a callable returning seconds, got {clock!r}")
    options: dict[str, Any] = {}
    if learn_from is not None:
        options["learn_from"] = _check_signal(learn_from)
    if reward_timeout is not None:
        options["reward_timeout"] = _check_timeout(reward_timeout)
    if timeout_outcome is not None:
        if timeout_outcome not in ("no_reward", "failure"):
            raise InvalidArgumentError(
                f"timeout_outcome must be 'no_reward' or 'failure', got {timeout_outcome!r}"
            )
        options["timeout_outcome"] = timeout_outcome
    return options


def _mismatch(path: Path, stored: tuple[str, Any], given: tuple[str, Any]) -> str:
    if stored[0] != given[0]:
        difference = f"the store holds a {stored[0]}, the policy given is a {given[0]}"
    else:
        keys = sorted(
            key for key in set(stored[1]) | set(given[1]) if stored[1].get(key) != given[1].get(key)
        )
        parts = [
            f"{key}: stored {stored[1].get(key)!r:.60}, given {given[1].get(key)!r:.60}"
            for key in keys
        ]
        difference = "; ".join(parts)
    return (
        f"{path}: the policy given is configured unlike the stored one ({difference}); "
        "omit policy= to resume the stored one, or pass replace_policy=True"
    )
