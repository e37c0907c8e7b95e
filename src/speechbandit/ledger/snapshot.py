"""What a learner rebuilds from its log, and the generic way to rebuild it from rows."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import attrs

from .errors import CorruptStoreError
from .events import CONFIG, DECISION, EXPIRY, REWARD, Row

__all__ = ["RewardRecord", "Snapshot", "snapshot_from_rows"]

#: (value, source, time) of one stored reward.
RewardRecord = tuple[float, str | None, float]


@attrs.define
class Snapshot:
    """The state of a ledger as its log says, ready for the learner.

    ``checkpoint`` is the latest policy checkpoint (its event's sequence
    number and the policy's ``to_dict()``); ``tail`` holds the learning
    updates logged after it, ``(arm, reward, time)`` in log order.
    ``decisions`` maps every decision id to its event's sequence number, in
    log order; ``pending`` maps the decisions still waiting for the reward of
    their condition (the ``learn_from`` signal when they were made), and not
    yet learnt from by another signal, to ``(arm, time, condition)``.
    """

    config: dict[str, Any] | None = None
    checkpoint: tuple[int, dict[str, Any]] | None = None
    tail: list[tuple[str, float, float]] = attrs.Factory(list)
    decisions: dict[str, int] = attrs.Factory(dict)
    pending: dict[str, tuple[str, float, str]] = attrs.Factory(dict)
    expired: dict[str, str] = attrs.Factory(dict)
    rewards: dict[str, dict[str, RewardRecord]] = attrs.Factory(dict)
    signals: set[str] = attrs.Factory(set)


def snapshot_from_rows(
    rows: Iterable[Row],
    path: Path,
    latest_checkpoint: Callable[[], tuple[int, dict[str, Any]] | None],
) -> Snapshot:
    """Rebuild a :class:`Snapshot` by one pass over the log's rows.

    ``latest_checkpoint`` gives, after the pass, the latest checkpoint of the
    rows; it must belong to the last event that carries one.
    """
    snapshot = Snapshot()
    decisions, pending, rewards = snapshot.decisions, snapshot.pending, snapshot.rewards
    tail = snapshot.tail
    carrier: int | None = None
    for seq, kind, at, did, arm, signal, value, source, learn, outcome, body in rows:
        if kind == DECISION:
            if snapshot.config is None:
                raise CorruptStoreError(f"{path}: the log does not start with a config event")
            if did is None or arm is None or signal is None or did in decisions:
                raise CorruptStoreError(
                    f"{path} event {seq}: decision id {did!r} is bad or repeats"
                )
            decisions[did] = seq
            pending[did] = (arm, at, signal)
            carrier = seq
            tail.clear()
        elif kind == REWARD:
            if did not in decisions or signal is None or value is None:
                raise CorruptStoreError(
                    f"{path} event {seq}: a reward for unknown decision {did!r}"
                )
            rewards.setdefault(did, {})[signal] = (value, source, at)
            snapshot.signals.add(signal)
            waiting = pending.get(did)
            if waiting is not None and (learn or waiting[2] == signal):
                del pending[did]
            if learn:
                tail.append((_arm(arm, path, seq), value, at))
        elif kind == EXPIRY:
            if did not in decisions or outcome is None:
                raise CorruptStoreError(
                    f"{path} event {seq}: an expiry of unknown decision {did!r}"
                )
            snapshot.expired[did] = outcome
            pending.pop(did, None)
            if learn:
                tail.append((_arm(arm, path, seq), 0.0, at))
        else:
            if body is None:
                raise CorruptStoreError(f"{path} event {seq}: a config or arm event without body")
            if kind == CONFIG:
                snapshot.config = body
                if body.get("reason") in ("created", "replaced"):
                    carrier = seq
                    tail.clear()
            else:
                if snapshot.config is None:
                    raise CorruptStoreError(f"{path}: the log does not start with a config event")
                carrier = seq
                tail.clear()
    checkpoint = latest_checkpoint()
    if snapshot.config is not None and (checkpoint is None or checkpoint[0] != carrier):
        raise CorruptStoreError(f"{path}: the policy checkpoint of event {carrier} is missing")
    snapshot.checkpoint = checkpoint
    return snapshot


def _arm(arm: str | None, path: Path, seq: int) -> str:
    if arm is None:
        raise CorruptStoreError(f"{path} event {seq}: a learning update without its arm")
    return arm
