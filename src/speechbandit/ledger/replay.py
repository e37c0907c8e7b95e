"""Rebuild a policy from a store's rewards alone, as an independent check of the ledger."""

from __future__ import annotations

import os
from typing import Any

from ..arms import arm_from_dict
from ..policies import ColdStart, policy_from_dict
from ..protocols import PersistentPolicy
from .errors import CorruptStoreError
from .store import EventStore, open_store

__all__ = ["replay"]


def replay(path: str | os.PathLike[str]) -> PersistentPolicy:
    """The policy of the store at ``path``, rebuilt from its first event by replaying every reward.

    Unlike :meth:`speechbandit.Learner.open`, which starts from the latest
    checkpoint, this starts from the policy as created (or as last replaced)
    and applies, in log order and with their logged times and their
    decisions' contexts, every learning reward, every expiry counted as a
    failure, every arm added or removed and, for a fleet robot, every
    ``fleet`` event (the fleet's entries it applied, in place). The log is
    checked first as :meth:`~speechbandit.Learner.open` checks it (a reward
    repeated in the file counts once). Its posteriors equal the live learner's, bit for bit,
    and so do a :class:`~speechbandit.ColdStart`'s ``remaining`` counts (each
    logged cold-start pull counted); its random generator is the initial one,
    since choices are not replayed.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "day1.db"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS, forgetting=0.9, seed=4)) as live:
    ...     for visitor in range(20):
    ...         _ = live.reward(live.decide().id, visitor % 3 / 2)
    ...     posteriors = live.posteriors()
    >>> replay(path).posteriors() == posteriors
    True
    """
    store = open_store(path, readonly=True)
    try:
        if store.is_new:
            raise CorruptStoreError(f"{path}: the store holds no ledger")
        store.snapshot()  # the log checked as a whole, as opening checks it
        return _replay_events(store)
    finally:
        store.close()


def _replay_events(store: EventStore) -> PersistentPolicy:
    policy: PersistentPolicy | None = None
    contexts: dict[str, dict[str, Any]] = {}
    rewards: dict[str, dict[str, float]] = {}  # for a policy that learns several signals
    seen: set[tuple[str, str]] = set()
    pulls: dict[str, int] = {}  # cold-start pulls logged since the policy was last rebuilt
    for seq, event in store.events(checkpoints=True):
        kind = event["type"]
        if pulls and (kind == "arm" or kind == "config"):
            policy = _pulled(policy, pulls)
        if kind == "config" and event["reason"] in ("created", "replaced"):
            checkpoint = event.get("checkpoint")
            if checkpoint is None:
                raise CorruptStoreError(f"{store.where(seq)}: config lacks its policy")
            try:
                policy = policy_from_dict(checkpoint)
            except Exception as exc:
                raise CorruptStoreError(f"{store.where(seq)}: bad policy: {exc}") from exc
            continue
        if policy is None:
            raise CorruptStoreError(f"{store.path}: the log does not start with a policy")
        if kind == "decision":
            contexts[event["id"]] = event["context"]
            if event["cold_start"]:
                pulls[event["arm"]] = pulls.get(event["arm"], 0) + 1
        elif kind in ("reward", "expiry"):
            once = (event["id"], event.get("signal", "\0expiry"))
            if once in seen:
                continue  # a record repeated in the file: read once, as opening does
            seen.add(once)
            if kind == "reward":
                rewards.setdefault(event["id"], {})[event["signal"]] = float(event["value"])
            if event["learn"]:
                value = float(event["value"])
                context = contexts[event["id"]]
                if kind == "reward" and getattr(policy, "signals", None):
                    policy.update(
                        event["arm"],
                        value,
                        context=context,
                        timestamp=event["time"],
                        rewards=rewards[event["id"]],  # type: ignore[call-arg]
                    )
                else:
                    policy.update(event["arm"], value, context=context, timestamp=event["time"])
        elif kind == "fleet":
            replay_logged = getattr(policy, "replay_logged", None)
            if replay_logged is None:
                raise CorruptStoreError(
                    f"{store.where(seq)}: a fleet event in the log of a lone robot"
                )
            try:
                replay_logged(event)
            except Exception as exc:  # a batch that does not read
                raise CorruptStoreError(f"{store.where(seq)}: bad fleet event: {exc}") from exc
        elif kind == "arm":
            if event["action"] == "add":
                policy.add_arm(arm_from_dict(event["arm_spec"]), **(event.get("options") or {}))
            else:
                policy.remove_arm(event["arm"])
    if policy is None:
        raise CorruptStoreError(f"{store.path}: the store holds no ledger")
    rebuilt = _pulled(policy, pulls)
    assert rebuilt is not None
    return rebuilt


def _pulled(policy: PersistentPolicy | None, pulls: dict[str, int]) -> PersistentPolicy | None:
    """``policy`` with the logged cold-start ``pulls`` taken off its counts (``pulls`` emptied)."""
    if not isinstance(policy, ColdStart) or not pulls:
        pulls.clear()
        return policy
    data = policy.to_dict()
    remaining = data["state"]["remaining"]
    for arm, count in pulls.items():
        if arm in remaining:
            remaining[arm] = max(remaining[arm] - count, 0)
    pulls.clear()
    rebuilt: PersistentPolicy = policy_from_dict(data)
    return rebuilt
