"""The Learner: a policy whose every decision and reward is a durable event."""

from __future__ import annotations

import functools
import importlib
import math
import numbers
import os
import socket
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any, Final, Literal, TypeVar, cast

from .. import checks
from ..arms import Arm, arm_from_dict, arm_to_dict
from ..beta import Beta
from ..closable import Closable
from ..errors import (
    ClosedError,
    ContextError,
    CorruptStoreError,
    InvalidArgumentError,
    InvalidRewardError,
    InvalidStateError,
    LedgerError,
    ReadOnlyError,
    SpeechBanditError,
    UnknownArmError,
    UnknownNameError,
)
from ..policies import ColdStart, policy_from_dict
from ..policies._base import check_reward
from ..protocols import NO_REWARD, BayesianPolicy, Context, NoReward, PersistentPolicy, Sync
from .decision import Decision, Reward
from .events import (
    DECISION,
    FLEET,
    MAX_DEPTH,
    OUTCOMES,
    arm_event,
    config_event,
    decision_event,
    expiry_event,
    fleet_event,
    json_copy,
    raw_json,
    reward_event,
)
from .ids import DecisionIds
from .snapshot import Pending, RewardRecord, TailStep
from .store import EventStore, open_store

__all__ = ["CHECKPOINT_EVERY", "RESERVED_COLUMNS", "Learner", "TimeoutOutcome"]

TimeoutOutcome = Literal["no_reward", "failure"]

#: Interaction-table columns that no reward signal may be named after.
RESERVED_COLUMNS: Final = frozenset(
    {"timestamp", "decision_id", "robot_id", "arm", "phase", "condition", "expired", "propensity"}
)

_DEFAULT_SIGNAL: Final = "R_u"
#: Every how many decisions one carries the policy's checkpoint. Opening
#: replays the choices and rewards after the latest one (checking each choice
#: against the log), so this bounds that work; between checkpoints a decision
#: costs no ``to_dict()`` and no kilobyte of JSON.
CHECKPOINT_EVERY: Final = 64
#: The latest time a clock may give: decision ids and datetimes hold it (year 9999).
_LAST_SECOND: Final = 253_402_300_799.0
_CLOCK: Final = checks.number(low=0.0, high=_LAST_SECOND)
_TIMEOUT: Final = checks.number(low=0.0, low_open=True, finite=False)
_RATING_HINT: Final = (
    "; a rating is not a reward: turn it into one with speechbandit.rewards.UserRating "
    '(R_u: 6 or more of 7 is a success), or store it as it is with signal="rating"'
)


def _check_signal(signal: object) -> str:
    name = checks.check_text("signal", signal)
    if name in RESERVED_COLUMNS:
        raise InvalidArgumentError(
            f"{name!r} cannot name a reward signal: it is an interaction-table column"
        )
    return name


def _check_timeout(timeout: object) -> float | None:
    """Seconds, or None for ``math.inf`` (never)."""
    if isinstance(timeout, timedelta):
        timeout = timeout.total_seconds()
    seconds = _TIMEOUT("reward_timeout", timeout)
    return None if math.isinf(seconds) else seconds


def _check_depth(value: object, what: str) -> None:
    """Refuse mappings and lists nested deeper than MAX_DEPTH, non-string keys, NaN, infinities."""
    stack: list[tuple[object, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, float):
            if not math.isfinite(item):
                raise InvalidArgumentError(f"{what} must be JSON-ready (finite numbers): {item!r}")
            continue
        if isinstance(item, Mapping):
            children: Iterable[object] = item.values()
            for key in item:
                if not isinstance(key, str):
                    raise InvalidArgumentError(f"{what} keys must be strings, got {key!r}")
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        if depth >= MAX_DEPTH:
            raise InvalidArgumentError(f"{what} is nested deeper than {MAX_DEPTH} levels")
        stack.extend((child, depth + 1) for child in children)


def _json_ready(value: object, what: str) -> Any:
    """A deep copy of ``value`` via JSON, or InvalidArgumentError if it is not JSON-ready."""
    _check_depth(value, what)  # NaN and infinities refused here, before any encoder
    try:
        return json_copy(value)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{what} must be JSON-ready (finite numbers): {exc}") from None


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


def _read_clock(clock: Callable[[], float]) -> float:
    try:
        now = clock()
    except SpeechBanditError:
        raise
    except Exception as exc:
        raise InvalidArgumentError(f"the clock failed: {exc!r}") from exc
    try:
        return _CLOCK("the clock's time", now)
    except InvalidArgumentError as exc:
        raise InvalidArgumentError(f"{exc} (seconds since the epoch)") from None


class Learner(Closable):
    """A policy behind a decision ledger: decide, reward later, never lose either.

    Every decision gets an id, its propensity and a snapshot of the
    posteriors, and is written to an append-only event log before
    :meth:`decide` returns; rewards are joined to it by id whenever they come,
    under any number of reward signals. Only the ``learn_from`` signal
    updates the policy, with the decision's stored context; the others are
    stored beside it. On opening, the state is rebuilt from the log: the
    latest policy checkpoint (written with every :data:`CHECKPOINT_EVERY`-th
    decision) plus what was logged after it, replayed in log order: each
    choice made again (and checked against the logged arm), each learning
    reward applied with its logged time and context, so the rebuilt policy is
    exactly the one the last process had, random generator included.

    Make one with :meth:`open`. Its methods may be called from several
    threads (a robot loop and a reward console, say): each call holds the
    learner's lock. One learner at a time may open a store file for writing,
    by whatever name, and any number read-only. A call that raises changes
    nothing, in memory or on disk.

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
        self._bayesian: BayesianPolicy | None = None
        self._config: dict[str, Any] = {}
        self._learn_from = _DEFAULT_SIGNAL
        self._timeout: float | None = None
        self._outcome: TimeoutOutcome = "no_reward"
        self._decisions: dict[str, int] = {}
        self._pending: dict[str, Pending] = {}
        self._expired: dict[str, str] = {}
        self._rewards: dict[str, dict[str, RewardRecord]] = {}
        self._signals: set[str] = set()
        self._ids = DecisionIds()
        self._since_checkpoint = 0
        self._checkpoint_every = CHECKPOINT_EVERY
        self._config_json: Any = None  # the configuration, encoded once per policy
        self._arm_json: dict[str, Any] = {}  # each arm's stored form, encoded once
        self._arms_seen: object = None  # the policy's arms when _arm_names was made
        self._arm_names: frozenset[str] = frozenset()
        self._last_time = -math.inf
        self._lock = threading.RLock()
        self._attached: list[Any] = []
        # A fleet member: its state also changes from the fleet stream; what it
        # applied is logged as ``fleet`` events and replayed in place.
        self._member: Any = None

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
        fleet: str | Sync | None = None,
        fleet_name: str | None = None,
    ) -> Learner:
        """Create the store at ``path``, or resume the one there.

        Parameters
        ----------
        path : str or path
            ``*.db`` for SQLite (WAL, ``synchronous=FULL``) or ``*.jsonl``
            for JSON Lines (any of :data:`~speechbandit.ledger.STORE_SUFFIXES`).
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
        fleet : Sync or str, optional
            Share what the policy learns with the other robots of a fleet: a
            :class:`~speechbandit.protocols.Sync` such as
            :class:`speechbandit.fleet.Fleet`, or the fleet's Redis URL
            (``redis://127.0.0.1:6379/0``, no credentials in it) with
            ``fleet_name``; ``robot_id`` is then required. See
            :mod:`speechbandit.fleet` (extra ``fleet``).
        fleet_name : str, optional
            The fleet, when ``fleet`` is a URL.

        Raises
        ------
        StoreLockedError
            Another learner has the store file open for writing (by any name).
        InvalidStateError
            ``policy`` is not configured like the stored one.
        CorruptStoreError
            The file is not a ledger or cannot be read; the message names the
            line or event. Nothing was written to it.
        """
        settings: dict[str, Any] = {
            "learn_from": learn_from,
            "reward_timeout": reward_timeout,
            "timeout_outcome": timeout_outcome,
            "robot_id": robot_id,
            "readonly": readonly,
            "replace_policy": replace_policy,
            "clock": clock,
        }
        if fleet is None and fleet_name is None:
            return cls._open(path, policy, settings)
        if isinstance(fleet, Sync):
            if fleet_name is not None:
                raise InvalidArgumentError("fleet_name= goes with a fleet URL, not a Sync")
            sync = fleet
        elif fleet is None or fleet_name is None or robot_id is None:
            raise InvalidArgumentError(
                "a fleet member needs fleet=, fleet_name= and robot_id= together"
            )
        else:
            sync = _sync_for_url(fleet, fleet_name)
        if robot_id is None:
            raise InvalidArgumentError("a fleet member needs a robot_id=")
        learner: Learner = sync.open_learner(path, policy, settings)
        return learner

    @classmethod
    def _open(
        cls,
        path: str | os.PathLike[str],
        policy: PersistentPolicy | None,
        settings: Mapping[str, Any],
    ) -> Learner:
        """:meth:`open` without a fleet; ``settings`` are its other keyword arguments."""
        learn_from, reward_timeout = settings["learn_from"], settings["reward_timeout"]
        timeout_outcome, robot_id = settings["timeout_outcome"], settings["robot_id"]
        readonly, replace_policy = settings["readonly"], settings["replace_policy"]
        clock = settings["clock"]
        options = _check_open_arguments(
            policy, learn_from, reward_timeout, timeout_outcome, robot_id, clock
        )
        readonly = checks.check_flag("readonly", readonly)
        replace_policy = checks.check_flag("replace_policy", replace_policy)
        ticks = clock if clock is not None else time.time
        now = _read_clock(ticks)  # a clock that fails leaves no store behind
        if policy is None and not readonly and isinstance(path, (str, os.PathLike)):
            if not os.path.exists(path) and os.path.isdir(os.path.dirname(os.path.abspath(path))):
                raise InvalidArgumentError(
                    f"{path} holds no ledger yet: pass policy= to create one"
                )
        store = open_store(path, readonly=readonly, create=policy is not None)
        learner = cls(
            store,
            robot_id=robot_id if robot_id is not None else f"{socket.gethostname()}:{os.getpid()}",
            clock=ticks,
        )
        learner._last_time = now
        try:
            if store.is_new:
                learner._create(policy, options, now)
            else:
                learner._rebuild()
                learner._resume(policy, options, now, replace_policy=replace_policy)
        except BaseException:
            store.discard()  # removes a file this open created, and nothing else
            learner._store = None
            raise
        return learner

    def _create(self, policy: PersistentPolicy | None, options: dict[str, Any], now: float) -> None:
        """Write a new store's first event (the policy and options), or refuse to."""
        store = self._live()
        if policy is None or store.readonly:
            hint = "" if store.readonly else ": pass policy= to create one"
            raise InvalidArgumentError(f"{store.path} holds no ledger yet{hint}")
        settings = {"learn_from": _DEFAULT_SIGNAL, "reward_timeout": None}
        settings["timeout_outcome"] = "no_reward"
        settings.update(options)
        self._use_policy(policy)
        self._apply_options(settings)
        self._write([self._config_event("created", now, checkpoint=True)])

    def _rebuild(self) -> None:
        """Rebuild from the log: the index of decisions, the options, and the policy."""
        store = self._live()
        snapshot = store.snapshot()
        if snapshot.config is None or snapshot.checkpoint is None:
            raise CorruptStoreError(f"{store.path}: the log holds no policy")
        seq, state = snapshot.checkpoint
        try:
            policy = policy_from_dict(state)
            self._use_policy(policy)
        except Exception as exc:  # any damage to the stored form, however it shows
            raise CorruptStoreError(f"{store.where(seq)}: bad checkpoint: {exc}") from exc
        self._apply_options(snapshot.config)
        self._decisions = snapshot.decisions
        self._pending = snapshot.pending
        self._expired = snapshot.expired
        self._rewards = snapshot.rewards
        self._signals = set(snapshot.signals)
        if self._decisions:
            self._ids = DecisionIds(after=next(reversed(self._decisions)))
        self._replay_tail(snapshot.tail)

    def _replay_tail(self, tail: list[TailStep]) -> None:
        """Replay what the log holds after the latest checkpoint: choices and rewards, in order."""
        store = self._live()
        decided: dict[int, dict[str, Any]] = {}
        for step in tail:
            if step.decision not in decided:
                decided[step.decision] = store.event(step.decision)
            event = decided[step.decision]
            try:
                if step.kind == FLEET:
                    if self._member is None:
                        raise CorruptStoreError("a fleet event in the log of a lone robot")
                    self._member.replay_logged(event)
                    del decided[step.decision]
                elif step.kind == DECISION:
                    self._since_checkpoint += 1
                    *_, arm = self._ask_policy(event["context"], event.get("allowed"))
                    if arm.name != step.arm:
                        raise CorruptStoreError(f"the choice replays as {arm.name}")
                else:
                    self._update(step.arm, step.value, step.time, event["context"], event["id"])
            except Exception as exc:
                raise CorruptStoreError(
                    f"{store.where(step.decision)}: the log cannot be replayed from its "
                    f"checkpoint ({exc}; logged arm {step.arm})"
                ) from exc

    def _resume(
        self,
        policy: PersistentPolicy | None,
        options: dict[str, Any],
        now: float,
        *,
        replace_policy: bool,
    ) -> None:
        """Check the given policy and options against the store; log what changed, in one write."""
        store = self._live()
        events: list[dict[str, Any]] = []
        if policy is not None:
            stored = (self._require_policy().name, self._config)
            given = (policy.name, _json_ready(policy.config(), "the policy configuration"))
            if given != stored:
                if not replace_policy:
                    raise InvalidStateError(_mismatch(store.path, stored, given))
                if store.readonly:
                    raise ReadOnlyError(
                        f"{store.path} is open read-only: cannot replace its policy"
                    )
                self._use_policy(policy)
                self._apply_options({**self._settings(), **options})
                events.append(self._config_event("replaced", now, checkpoint=True))
                self._since_checkpoint = 0
        changed = {k: v for k, v in options.items() if self._settings()[k] != v}
        if changed:
            if store.readonly:
                raise ReadOnlyError(
                    f"{store.path} is open read-only: cannot change {', '.join(sorted(changed))}"
                )
            self._apply_options({**self._settings(), **changed})
            events.append(self._config_event("options", now, checkpoint=False))
        if store.readonly:
            return
        due = self._due(now)
        events += self._expiry_events(due, now)
        if events:
            self._write(events)
        self._close_due(due, now)

    def _use_policy(self, policy: PersistentPolicy) -> None:
        self._config = _json_ready(policy.config(), "the policy configuration")
        self._config_json = raw_json(self._config)
        self._arm_json = {}
        self._policy = policy
        inner = policy.policy if isinstance(policy, ColdStart) else policy
        bayesian = isinstance(inner, BayesianPolicy) and getattr(inner, "bayesian", True)
        self._bayesian = inner if bayesian else None  # type: ignore[assignment]
        every = getattr(inner, "checkpoint_every", CHECKPOINT_EVERY)
        self._checkpoint_every = every if isinstance(every, int) and every >= 1 else 1
        member = inner if callable(getattr(inner, "take_unlogged", None)) else None
        self._member = member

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

    def _config_event(self, reason: str, now: float, *, checkpoint: bool) -> dict[str, Any]:
        policy = self._require_policy()
        return config_event(
            now,
            self._robot,
            reason=reason,
            policy=policy.name,
            policy_config=self._config,
            settings=self._settings(),
            checkpoint=policy.to_dict() if checkpoint else None,
        )

    # -- plumbing -----------------------------------------------------------

    def _live(self) -> EventStore:
        if self._store is None:
            raise ClosedError("the learner is closed", component="ledger")
        return self._store

    def _require_policy(self) -> PersistentPolicy:
        if self._policy is None:
            raise ClosedError(
                "the learner has no policy (its store holds no ledger)", component="ledger"
            )
        return self._policy

    def _writable(self) -> EventStore:
        store = self._live()
        if store.readonly:
            raise ReadOnlyError(f"{store.path} was opened read-only")
        return store

    def _absorb(self) -> None:
        """A fleet member takes in the fleet entries that came (logged with the next write)."""
        if self._member is not None:
            self._member.absorb()

    def _write(self, events: list[dict[str, Any]]) -> list[int]:
        """Append ``events`` in one write; if that fails, stop (the policy may be ahead).

        A fleet member's entries applied since the last write go first, as a
        ``fleet`` event: they changed the policy before anything in ``events``.
        """
        store = self._writable()
        batches = self._member.take_unlogged() if self._member is not None else None
        if batches:
            events = [fleet_event(self._last_time, self._robot, batches=batches), *events]
        try:
            seqs = store.append(events)
        except (TypeError, ValueError) as exc:  # encoding, before anything reached the disk
            self._stop()
            raise InvalidArgumentError(f"cannot store the event: {exc}") from exc
        except BaseException:
            self._stop()
            raise
        return seqs[1:] if batches else seqs

    def _stop(self) -> None:
        """Close after a failed write: only a reopen (from what is durable) may continue."""
        try:
            self.close()
        except (OSError, LedgerError):
            self._store = None

    def _now(self) -> float:
        now = _read_clock(self._clock)
        # Log times never go back, so timeouts and half-life decay see a monotone clock.
        self._last_time = max(self._last_time, now)
        return self._last_time

    def _update(
        self,
        arm: str,
        reward: float,
        at: float,
        context: dict[str, Any],
        decision_id: str | None = None,
    ) -> bool:
        """Teach the policy; False if it refused the context (its state is then unchanged).

        A refusal is deterministic, so a replay of the log refuses the same
        update and reaches the same state.
        """
        policy = self._require_policy()
        try:
            if decision_id is not None and getattr(policy, "signals", None):
                # A policy that learns several signals (ConstrainedThompson) gets the
                # decision's rewards stored up to now (the learning one included) beside
                # the learning value.
                stored = self._rewards.get(decision_id, {})
                rewards = {name: r.value for name, r in stored.items() if r.time <= at}
                policy.update(arm, reward, context=context, timestamp=at, rewards=rewards)  # type: ignore[call-arg]
            else:
                policy.update(arm, reward, context=context, timestamp=at)
        except ContextError:
            return False
        return True

    def _context_of(self, pending: Pending) -> dict[str, Any]:
        if pending.context is None:
            pending.context = self._live().event(pending.seq)["context"]
        return pending.context

    def _has_arm(self, name: str) -> bool:
        arms = self._require_policy().arms
        if arms != self._arms_seen:  # the same arms: compared element by element, by identity
            self._arms_seen, self._arm_names = arms, frozenset(arm.name for arm in arms)
        return name in self._arm_names

    # -- the reward timeout ---------------------------------------------------

    def _due(self, now: float) -> list[tuple[str, Pending]]:
        """The pending decisions older than ``reward_timeout`` (nothing is changed)."""
        if self._timeout is None or not self._pending:
            return []
        deadline = now - self._timeout
        due = []
        for did, pending in self._pending.items():
            if pending.time > deadline:
                break
            due.append((did, pending))
        return due

    def _expiry_events(self, due: list[tuple[str, Pending]], now: float) -> list[dict[str, Any]]:
        failure = self._outcome == "failure"
        return [
            expiry_event(
                now,
                self._robot,
                decision_id=did,
                arm=pending.arm,
                outcome=self._outcome,
                learn=failure and self._has_arm(pending.arm),
            )
            for did, pending in due
        ]

    def _close_due(self, due: list[tuple[str, Pending]], now: float) -> None:
        """After their expiries were written: close the decisions, learn the failures."""
        learn = self._outcome == "failure"
        for did, pending in due:
            del self._pending[did]
            self._expired[did] = self._outcome
            if learn and self._has_arm(pending.arm):
                self._update(pending.arm, 0.0, now, self._context_of(pending))

    def _sweep(self, now: float) -> None:
        """Close the pending decisions older than ``reward_timeout``, durably."""
        due = self._due(now)
        if due:
            self._write(self._expiry_events(due, now))
            self._close_due(due, now)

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
            numbers); stored with the decision, given back to the policy
            with its reward, and exported as columns.
        allowed : iterable of arms or arm names, optional
            Restrict this choice to some arms.
        """
        self._writable()
        self._require_policy()
        self._absorb()
        now = self._now()
        ctx = self._check_context(context)
        choices = self._check_allowed(allowed)
        due = self._due(now)
        backup = self._learn_expiries(due, now)
        try:
            decision, event = self._choose(ctx, choices, now)
        except BaseException:
            if backup is not None:
                self._use_policy(policy_from_dict(backup))
            raise
        (*_, seq) = self._write([*self._expiry_events(due, now), event])
        self._since_checkpoint = 0 if "checkpoint" in event else self._since_checkpoint + 1
        for did, _pending in due:
            del self._pending[did]
            self._expired[did] = self._outcome
        self._decisions[decision.id] = seq
        self._pending[decision.id] = Pending(decision.arm.name, now, self._learn_from, seq, ctx)
        return decision

    def _check_context(self, context: object) -> dict[str, Any]:
        if context is None:
            return {}
        if not isinstance(context, Mapping):
            raise ContextError(f"context must be a mapping or None, got {type(context).__name__}")
        try:
            ready: dict[str, Any] = _json_ready(context, "context")
        except InvalidArgumentError as exc:
            raise ContextError(str(exc)) from None
        return ready

    def _check_allowed(self, allowed: object) -> list[Arm | str] | None:
        if allowed is None:
            return None
        if isinstance(allowed, (str, bytes, Arm)) or not isinstance(allowed, Iterable):
            raise InvalidArgumentError(
                f"allowed must be a list of arms or arm names, got {allowed!r:.80}"
            )
        choices = list(allowed)
        names = {arm.name for arm in self._require_policy().arms}
        for choice in choices:
            name = choice if isinstance(choice, str) else getattr(choice, "name", None)
            if not isinstance(name, str) or name not in names:
                raise UnknownArmError(f"{choice!r:.60} is not an arm of the policy")
        if not choices:
            raise InvalidArgumentError("allowed names no arm: at least one must be allowed")
        return choices

    def _learn_expiries(self, due: list[tuple[str, Pending]], now: float) -> dict[str, Any] | None:
        """Teach the policy the failures of ``due`` before it chooses; its state before, if so."""
        if self._outcome != "failure" or not due:
            return None
        policy = self._require_policy()
        backup = policy.to_dict()
        try:
            for _did, pending in due:
                if self._has_arm(pending.arm):
                    self._update(pending.arm, 0.0, now, self._context_of(pending))
        except BaseException:
            self._use_policy(policy_from_dict(backup))
            raise
        return backup

    def _ask_policy(
        self, ctx: dict[str, Any], allowed: list[Arm | str] | list[str] | None
    ) -> tuple[bool, dict[str, float], dict[str, Beta], Arm]:
        """The calls of one choice, always the same ones in the same order (replay repeats them)."""
        policy = self._require_policy()
        choices: list[Arm | str] | None = None if allowed is None else list(allowed)
        is_cold_start = getattr(policy, "is_cold_start", None)
        cold = bool(is_cold_start(choices)) if callable(is_cold_start) else False
        shares = {name: float(p) for name, p in policy.propensities(ctx, allowed=choices).items()}
        posteriors = self._bayesian.posteriors() if self._bayesian is not None else {}
        return cold, shares, posteriors, policy.select(ctx, allowed=choices)

    def _choose(
        self, ctx: dict[str, Any], allowed: list[Arm | str] | None, now: float
    ) -> tuple[Decision, dict[str, Any]]:
        """Ask the policy, and build the decision and its event (nothing is written)."""
        policy = self._require_policy()
        cold, shares, posteriors, arm = self._ask_policy(ctx, allowed)
        if not math.isfinite(sum(shares.values())):
            raise InvalidArgumentError(f"{policy.name} gave propensities that are not finite")
        carry = self._since_checkpoint + 1 >= self._checkpoint_every
        if carry and self._member is not None:
            carry = bool(self._member.checkpoint_ready())  # a fleet robot's long unpublished tail
        did = self._ids.next(now)
        spec = self._arm_json.get(arm.name)
        if spec is None:
            spec = self._arm_json[arm.name] = raw_json(arm_to_dict(arm))
        event = decision_event(
            now,
            self._robot,
            decision_id=did,
            arm=arm.name,
            arm_spec=spec,
            context=ctx,
            propensities=shares,
            policy=policy.name,
            policy_config=self._config_json,
            posteriors={name: [b.alpha, b.beta] for name, b in posteriors.items()},
            cold_start=cold,
            learn_from=self._learn_from,
            allowed=None
            if allowed is None
            else [a if isinstance(a, str) else a.name for a in allowed],
            checkpoint=policy.to_dict() if carry else None,
        )
        decision = Decision(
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
        return decision, event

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
            In [0, 1] for the ``learn_from`` signal (a raw 1-7 rating is not
            one: :class:`speechbandit.rewards.UserRating` turns it into R_u);
            any finite number for the others (``signal="rating"``, say).
            :data:`speechbandit.NO_REWARD` (the visitor walked away without
            rating) closes the decision at once as missing data, as
            ``reward_timeout`` would, with no update; for another signal it
            stores nothing and returns False.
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
        UnknownNameError, InvalidStateError, InvalidStateError
            And :class:`InvalidRewardError` for a bad value; nothing changes,
            not even the expiry of other decisions that are due.
        """
        self._writable()
        self._absorb()
        now = self._now()
        seq = self._decisions.get(decision_id) if isinstance(decision_id, str) else None
        if seq is None:
            raise UnknownNameError(f"no decision in {self.path} has id {decision_id!r:.60}")
        name = self._learn_from if signal is None else _check_signal(signal)
        if source is not None:
            checks.check_text("source", source, empty=True)
        learning = name == self._learn_from
        due = self._due(now)
        if value is NO_REWARD:
            return self._close_without_reward(decision_id, learning, now, due)
        number = _learning_value(value) if learning else _signal_value(value, name)
        self._refuse_closed(decision_id, name, number, due)
        stored = self._rewards.get(decision_id)
        earlier = None if stored is None else stored.get(name)
        if earlier is not None:
            if earlier.value == number:
                return False
            raise InvalidStateError(
                f"decision {decision_id} already has {name}={earlier.value!r} (from "
                f"{earlier.source or 'an unnamed source'} at {_utc(earlier.time).isoformat()}); "
                f"refusing {number!r}"
            )
        waiting = self._pending.get(decision_id)
        decided = self._live().event(seq) if waiting is None else None
        arm = waiting.arm if waiting is not None else str(decided["arm"])  # type: ignore[index]
        learn = learning and self._has_arm(arm)
        event = reward_event(
            now,
            self._robot,
            decision_id=decision_id,
            arm=arm,
            signal=name,
            value=number,
            source=source,
            learn=learn,
        )
        self._write([*self._expiry_events(due, now), event])
        self._close_due(due, now)
        self._store_reward(decision_id, name, RewardRecord(number, source, now))
        if waiting is not None and (learn or waiting.condition == name):
            del self._pending[decision_id]
        if learn:
            context = self._context_of(waiting) if waiting else decided["context"]  # type: ignore[index]
            if not self._update(arm, number, now, context, decision_id):
                raise ContextError(
                    f"the reward of decision {decision_id} is stored, but the policy refused to "
                    "learn from it in its context (its state is unchanged)"
                )
        return True

    def _refuse_closed(
        self, decision_id: str, name: str, number: float, due: list[tuple[str, Pending]]
    ) -> None:
        """InvalidStateError if the decision is closed, or closes now by the timeout."""
        expired = self._expired.get(decision_id)
        if expired is None and any(did == decision_id for did, _ in due):
            expired = self._outcome
        if expired is not None:
            raise InvalidStateError(
                f"decision {decision_id} was closed as {expired!r} (no learning reward came); "
                f"it takes no more rewards ({name}={number!r} refused)"
            )

    def _store_reward(self, decision_id: str, name: str, record: RewardRecord) -> None:
        stored = self._rewards.get(decision_id)
        if stored is None:
            self._rewards[decision_id] = {name: record}
        else:
            stored[name] = record
        self._signals.add(name)

    def _close_without_reward(
        self, decision_id: str, learning: bool, now: float, due: list[tuple[str, Pending]]
    ) -> bool:
        """NO_REWARD for the learning signal: close the decision as missing data."""
        if not learning or decision_id in self._expired:
            return False
        learnt = (self._rewards.get(decision_id) or {}).get(self._learn_from)
        if learnt is not None:
            raise InvalidStateError(
                f"decision {decision_id} already has {self._learn_from}={learnt.value!r}; "
                "refusing NO_REWARD"
            )
        waiting = self._pending.get(decision_id)
        if waiting is None or any(did == decision_id for did, _ in due):
            return False  # no longer waiting, or closed by the timeout right now
        event = expiry_event(
            now,
            self._robot,
            decision_id=decision_id,
            arm=waiting.arm,
            outcome="no_reward",
            learn=False,
        )
        self._write([*self._expiry_events(due, now), event])
        self._close_due(due, now)
        del self._pending[decision_id]
        self._expired[decision_id] = "no_reward"
        return True

    # -- arms ---------------------------------------------------------------

    @_locked
    def add_arm(self, arm: Arm, **options: Any) -> None:
        """Add an arm to the policy (``options`` go to its ``add_arm``, JSON-ready), logged."""
        self._writable()
        policy = self._require_policy()
        if not isinstance(arm, Arm):
            raise InvalidArgumentError(f"add_arm needs an Arm, got {arm!r:.60}")
        spec = arm_to_dict(arm)
        stored_options = _json_ready(options, "add_arm options")
        now = self._now()
        backup = policy.to_dict()
        policy.add_arm(arm, **options)
        self._arm_event("add", arm.name, spec, stored_options, now, backup)

    @_locked
    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm from the policy, logged; its pending decisions still take rewards."""
        self._writable()
        policy = self._require_policy()
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if not isinstance(name, str):
            raise UnknownArmError(f"{arm!r:.60} is not an arm")
        try:
            target = next(a for a in policy.arms if a.name == name)
        except StopIteration:
            raise UnknownArmError(f"{name!r} is not an arm of the policy") from None
        now = self._now()
        backup = policy.to_dict()
        policy.remove_arm(name)
        self._arm_event("remove", name, arm_to_dict(target), {}, now, backup)

    def _arm_event(
        self,
        action: str,
        name: str,
        spec: dict[str, Any],
        options: Any,
        now: float,
        backup: dict[str, Any],
    ) -> None:
        policy = self._require_policy()
        try:
            config = _json_ready(policy.config(), "the policy configuration")
            checkpoint = policy.to_dict()
        except BaseException:
            self._use_policy(policy_from_dict(backup))
            raise
        self._config = config
        self._config_json = raw_json(config)
        self._arm_json = {}
        event = arm_event(
            now,
            self._robot,
            action=action,
            arm=name,
            arm_spec=spec,
            options=options,
            checkpoint=checkpoint,
        )
        self._write([event])
        self._since_checkpoint = 0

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
        """The decision ``decision_id`` as stored, rewards joined so far included.

        A writer first closes the decisions that ``reward_timeout`` has made
        due, so ``expired`` is up to date.
        """
        seq = self._decisions.get(decision_id) if isinstance(decision_id, str) else None
        if seq is None:
            raise UnknownNameError(f"no decision in {self.path} has id {decision_id!r:.60}")
        if not self._live().readonly:
            self._sweep(self._now())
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
                    signal: Reward(record.value, record.source, _utc(record.time))
                    for signal, record in self._rewards.get(decision_id, {}).items()
                },
                expired=self._expired.get(decision_id),
            )
        except Exception as exc:
            raise CorruptStoreError(
                f"{self.path}: decision {decision_id} is malformed: {exc}"
            ) from exc

    @_locked
    def posterior(self, arm: Arm | str) -> Beta:
        """The policy's current posterior of ``arm``."""
        self._require_policy()
        if self._bayesian is None:
            raise InvalidArgumentError(f"{self._require_policy().name} keeps no posterior")
        return self._bayesian.posterior(arm)

    @_locked
    def posteriors(self) -> dict[str, Beta]:
        """Every arm's posterior by name; empty for a policy without posteriors."""
        self._require_policy()
        return self._bayesian.posteriors() if self._bayesian is not None else {}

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

    def __repr__(self) -> str:
        where = "closed" if self._store is None else str(self._store.path)
        return f"Learner({where}, decisions={len(self._decisions)}, pending={len(self._pending)})"


def _learning_value(value: object) -> float:
    """A learning reward in [0, 1]; a number above 1 is told it looks like a rating."""
    try:
        return check_reward(value)
    except InvalidRewardError as exc:
        rating = (
            isinstance(value, numbers.Real)
            and not isinstance(value, bool)
            and _finite_above_one(value)
        )
        if rating:
            raise InvalidRewardError(f"{exc}{_RATING_HINT}") from None
        raise


def _finite_above_one(value: numbers.Real) -> bool:
    try:
        number = float(value)
    except (OverflowError, ValueError):
        return False
    return math.isfinite(number) and number > 1.0


def _signal_value(value: object, signal: str) -> float:
    """A value of a signal the policy does not learn from: any finite number, not a bool."""
    check = checks.number(error=InvalidRewardError)
    try:
        return float(check(f"a {signal} reward", value))
    except InvalidRewardError:
        raise InvalidRewardError(
            f"a {signal} reward must be a finite number (not true/false), got {value!r:.60}"
        ) from None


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
            f"(every speechbandit policy), got {policy!r:.60}"
        )
    if robot_id is not None:
        checks.check_text("robot_id", robot_id)
    if clock is not None and not callable(clock):
        raise InvalidArgumentError(f"clock must be a callable returning seconds, got {clock!r}")
    options: dict[str, Any] = {}
    if learn_from is not None:
        options["learn_from"] = _check_signal(learn_from)
    if reward_timeout is not None:
        options["reward_timeout"] = _check_timeout(reward_timeout)
    if timeout_outcome is not None:
        options["timeout_outcome"] = checks.check_choice(
            "timeout_outcome", timeout_outcome, OUTCOMES
        )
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


#: The Sync a fleet URL names: (module, class), imported on first use like the package's
#: public names, so the ledger holds no import of the robot wing (docs/architecture.md).
_SYNC_FOR_URL: Final = ("speechbandit.fleet", "Fleet")


def _sync_for_url(url: object, fleet_name: object) -> Sync:
    """The :class:`Sync` of ``Learner.open(fleet=URL, fleet_name=...)``."""
    module, name = _SYNC_FOR_URL
    sync: Sync = getattr(importlib.import_module(module), name)(url, fleet_name)
    return sync
