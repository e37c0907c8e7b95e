"""The decision ledger: every decision gets an id, its propensity and a posterior snapshot.

Rewards join their decision later (delayed, duplicated or missing), under
any number of reward signals, and nothing acknowledged is lost across
crashes and restarts: the store is an append-only, fsynced event log (SQLite
or JSON Lines) from which the learner is rebuilt exactly.

Examples
--------
>>> import tempfile, pathlib
>>> from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
>>> from speechbandit.ledger import interactions
>>> path = pathlib.Path(tempfile.mkdtemp()) / "sota.db"
>>> policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=5), pulls_per_arm=1, seed=5)
>>> with Learner.open(path, policy, reward_timeout=600) as learner:
...     decision = learner.decide({"group_size": 3})
...     learner.reward(decision.id, 1.0, source="observers")
...     learner.reward(decision.id, 1.0)  # a duplicate delivery: ignored
True
False
>>> [(row["arm"], row["phase"], row["R_u"]) for row in interactions(path)]
[('FC', 'cold_start', 1.0)]
"""

from __future__ import annotations

from ..errors import (
    CorruptStoreError,
    LedgerError,
    LedgerWarning,
    LegacyStoreError,
    ReadOnlyError,
    StoreLockedError,
    StoreWriteError,
    TornRecordWarning,
    _renamed,
)
from .decision import Decision, Reward
from .export import export_csv, interactions
from .jsonl import JSONLStore
from .learner import Learner, TimeoutOutcome
from .legacy import upgrade_store
from .replay import replay
from .sqlite import SQLiteStore
from .store import STORE_SUFFIXES, EventStore, open_store

__all__ = [
    "CorruptStoreError",
    "Decision",
    "EventStore",
    "JSONLStore",
    "Learner",
    "LedgerError",
    "LedgerWarning",
    "LegacyStoreError",
    "ReadOnlyError",
    "Reward",
    "SQLiteStore",
    "STORE_SUFFIXES",
    "StoreLockedError",
    "StoreWriteError",
    "TimeoutOutcome",
    "TornRecordWarning",
    "export_csv",
    "interactions",
    "open_store",
    "replay",
    "upgrade_store",
]

__getattr__ = _renamed(
    __name__,
    "ConflictingRewardError",
    "ExpiredDecisionError",
    "LedgerClosedError",
    "PolicyMismatchError",
    "UnknownDecisionError",
)
