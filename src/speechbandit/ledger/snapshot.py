"""What a learner rebuilds from its log, and the one way to rebuild it from rows.

Both backends feed their rows to :func:`snapshot_from_rows`, which checks the
log as a whole as strictly as the learner checks its calls: every reward and
expiry names a known decision and that decision's arm, the policy learns only
from the signal it was told to, a decision closed by an expiry takes no more
rewards, and a reward that repeats (in a deliberately renumbered merge; the
stores refuse repeated records) is read once, while one that contradicts an
earlier one is an error.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

import attrs

from .errors import CorruptStoreError
from .events import CONFIG, DECISION, EXPIRY, FLEET, REWARD, Row

__all__ = ["Pending", "Prefix", "RewardRecord", "Snapshot", "TailStep", "snapshot_from_rows"]


class RewardRecord(NamedTuple):
    """One stored reward: its value, who gave it, when."""

    value: float
    source: str | None
    time: float


class TailStep(NamedTuple):
    """What was logged after the latest checkpoint, replayed on opening in log order.

    ``kind`` is :data:`~speechbandit.ledger.events.DECISION` (make the
    choice of the decision at ``decision`` again: it must give ``arm``) or
    :data:`~speechbandit.ledger.events.REWARD` (learn ``value`` for ``arm`` at
    ``time``, in the context of the decision at ``decision``) or
    :data:`~speechbandit.ledger.events.FLEET` (apply the fleet entries of the
    event at ``decision``).
    """

    kind: int
    arm: str
    value: float
    time: float
    decision: int


# Made at C speed (the classes' own __new__ is a Python function): a log of a
# million events makes hundreds of thousands of them.
_record: Callable[[tuple[float, str | None, float]], RewardRecord] = functools.partial(
    tuple.__new__, RewardRecord
)
_step: Callable[[tuple[int, str, float, float, int]], TailStep] = functools.partial(
    tuple.__new__, TailStep
)


@attrs.define
class Pending:
    """A decision still waiting for the reward of its ``condition``.

    ``seq`` is its event's sequence number; ``context`` is read from that
    event the first time the policy needs it (most pending decisions never
    need it again).
    """

    arm: str
    time: float
    condition: str
    seq: int
    context: dict[str, Any] | None = None


@attrs.define
class Snapshot:
    """The state of a ledger as its log says, ready for the learner.

    ``checkpoint`` is the latest policy checkpoint (its event's sequence
    number and the policy's ``to_dict()``); ``tail`` holds the decisions and
    learning updates logged after it, in log order (:class:`TailStep`).
    ``decisions`` maps every decision id to its event's sequence number, in
    log order; ``pending`` maps the
    decisions still waiting for the reward of their condition (the
    ``learn_from`` signal when they were made), and not yet learnt from by
    another signal.
    """

    config: dict[str, Any] | None = None
    checkpoint: tuple[int, dict[str, Any]] | None = None
    tail: list[TailStep] = attrs.Factory(list)
    decisions: dict[str, int] = attrs.Factory(dict)
    pending: dict[str, Pending] = attrs.Factory(dict)
    expired: dict[str, str] = attrs.Factory(dict)
    rewards: dict[str, dict[str, RewardRecord]] = attrs.Factory(dict)
    signals: set[str] = attrs.Factory(set)


@attrs.define
class Prefix:
    """The state of the log before its latest checkpoint, read by a backend without a loop.

    ``snapshot`` holds the decisions, pending ones, expiries, rewards and
    signals of the records before the checkpoint (and ``config`` the config
    in force there); ``arms`` maps every decision id to its arm.
    """

    snapshot: Snapshot
    arms: dict[str, str]
    learn_from: str | None


def snapshot_from_rows(
    rows: Iterable[Row],
    where: Callable[[int], str],
    latest_checkpoint: Callable[[], tuple[int, dict[str, Any]] | None],
    prefix: Prefix | None = None,
) -> Snapshot:
    """Rebuild a :class:`Snapshot` by one pass over the log's rows, checking it.

    ``latest_checkpoint`` gives, after the pass, the latest checkpoint of the
    rows; it must belong to the last event that carries one. With
    ``prefix``, ``rows`` start at the latest checkpoint and the state before
    it is ``prefix``'s (its records' whole-log checks are ``verify``'s).
    """
    snapshot = Snapshot() if prefix is None else prefix.snapshot
    decisions, pending, rewards = snapshot.decisions, snapshot.pending, snapshot.rewards
    expired, tail = snapshot.expired, snapshot.tail
    arms: dict[str, str] = {} if prefix is None else prefix.arms
    learn_from: str | None = None if prefix is None else prefix.learn_from
    carrier: int | None = None

    def corrupt(seq: int, problem: str) -> CorruptStoreError:
        return CorruptStoreError(f"{where(seq)}: {problem}")

    for seq, kind, at, did, arm, signal, value, source, learn, outcome, body, carries in rows:
        if kind == REWARD:
            known = arms.get(did)  # type: ignore[arg-type]
            if known is None or signal is None or value is None:
                raise corrupt(seq, f"a reward for unknown decision {did!r}")
            if arm != known:
                raise corrupt(
                    seq, f"a reward for {did} names arm {arm!r}; the decision's is {known!r}"
                )
            entry = rewards.get(did)  # type: ignore[arg-type]
            earlier = None if entry is None else entry.get(signal)
            if earlier is not None:
                if earlier.value != value:
                    raise corrupt(
                        seq,
                        f"a second {signal} reward for {did} ({value!r}; stored {earlier.value!r})",
                    )
                continue  # the same reward twice (a merged log): read once
            if did in expired:
                raise corrupt(seq, f"a reward for {did}, which was closed as {expired[did]!r}")
            if learn and signal != learn_from:
                raise corrupt(
                    seq, f"a {signal} reward marked as learnt; the policy learns {learn_from}"
                )
            record = _record((value, source, at))
            if entry is None:
                rewards[did] = {signal: record}  # type: ignore[index]
            else:
                entry[signal] = record
            snapshot.signals.add(signal)
            waiting = pending.get(did)  # type: ignore[arg-type]
            if waiting is not None and (learn or waiting.condition == signal):
                del pending[did]  # type: ignore[arg-type]
            if learn:
                tail.append(_step((REWARD, known, value, at, decisions[did])))  # type: ignore[index]
        elif kind == DECISION:
            if learn_from is None:
                raise corrupt(seq, "the log does not start with a config event")
            if did is None or arm is None or signal is None or did in decisions:
                raise corrupt(seq, f"decision id {did!r} is bad or repeats")
            decisions[did] = seq
            arms[did] = arm
            pending[did] = Pending(arm, at, signal, seq)
            if carries:
                carrier = seq
                tail.clear()
            else:
                tail.append(_step((DECISION, arm, 0.0, at, seq)))
        elif kind == EXPIRY:
            known = arms.get(did)  # type: ignore[arg-type]
            if known is None or outcome is None:
                raise corrupt(seq, f"an expiry of unknown decision {did!r}")
            if arm != known:
                raise corrupt(
                    seq, f"an expiry of {did} names arm {arm!r}; the decision's is {known!r}"
                )
            if did in expired:
                if expired[did] != outcome:
                    raise corrupt(seq, f"{did} was closed twice, differently")
                continue
            if did not in pending:
                raise corrupt(seq, f"an expiry of {did}, which was no longer waiting")
            expired[did] = outcome
            del pending[did]
            if learn:
                tail.append(_step((REWARD, known, 0.0, at, decisions[did])))
        elif kind == FLEET:
            if learn_from is None:
                raise corrupt(seq, "the log does not start with a config event")
            tail.append(_step((FLEET, "", 0.0, at, seq)))
        else:
            if body is None:
                raise corrupt(seq, "a config or arm event without body")
            if kind == CONFIG:
                if learn_from is None and body["reason"] != "created":
                    raise corrupt(seq, "the log does not start with the store's creation")
                snapshot.config = body
                learn_from = body["learn_from"]
                if body["reason"] in ("created", "replaced"):
                    if not carries:
                        raise corrupt(seq, "the policy of this config event is missing")
                    carrier = seq
                    tail.clear()
            else:
                if learn_from is None:
                    raise corrupt(seq, "the log does not start with a config event")
                if not carries:
                    raise corrupt(seq, "the policy checkpoint of this arm event is missing")
                carrier = seq
                tail.clear()
    checkpoint = latest_checkpoint()
    if snapshot.config is not None and (checkpoint is None or checkpoint[0] != carrier):
        place = "the log" if carrier is None else where(carrier)
        raise CorruptStoreError(f"{place}: the policy checkpoint of this event is missing")
    snapshot.checkpoint = checkpoint
    return snapshot
