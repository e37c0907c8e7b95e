"""Rebuild a policy from a store's rewards alone, as an independent check of the ledger."""

from __future__ import annotations

import os

from ..arms import arm_from_dict
from ..policies import policy_from_dict
from ..protocols import PersistentPolicy
from .errors import CorruptStoreError
from .learner import _takes_timestamp
from .store import open_store

__all__ = ["replay"]


def replay(path: str | os.PathLike[str]) -> PersistentPolicy:
    """The policy of the store at ``path``, rebuilt from its first event by replaying every reward.

    Unlike :meth:`speechbandit.Learner.open`, which starts from the latest
    checkpoint, this starts from the policy as created (or as last replaced)
    and applies, in log order and with their logged times, every learning
    reward, every expiry counted as a failure, and every arm added or
    removed. Its posteriors equal the live learner's, bit for bit; its random
    generator and cold-start counts are the initial ones, since choices are
    not replayed.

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
    policy: PersistentPolicy | None = None
    timestamps = False
    try:
        for seq, event in store.events(checkpoints=True):
            kind = event["type"]
            if kind == "config" and event.get("reason") in ("created", "replaced"):
                checkpoint = event.get("checkpoint")
                if checkpoint is None:
                    raise CorruptStoreError(f"{store.where(seq)}: config lacks its policy")
                policy = policy_from_dict(checkpoint)
                timestamps = _takes_timestamp(policy)
                continue
            if policy is None:
                raise CorruptStoreError(f"{store.path}: the log does not start with a policy")
            if kind in ("reward", "expiry") and event["learn"]:
                value = float(event["value"]) if kind == "reward" else 0.0
                if timestamps:
                    policy.update(event["arm"], value, timestamp=event["time"])
                else:
                    policy.update(event["arm"], value)
            elif kind == "arm":
                if event["action"] == "add":
                    policy.add_arm(arm_from_dict(event["arm_spec"]), **(event.get("options") or {}))
                else:
                    policy.remove_arm(event["arm"])
    finally:
        store.close()
    if policy is None:
        raise CorruptStoreError(f"{path}: the store holds no ledger")
    return policy
