"""Exceptions and warnings of the decision ledger.

::

    SpeechBanditError
     +-- InvalidArgumentError (ValueError)
     |    +-- UnknownDecisionError      no decision has that id
     |    +-- ConflictingRewardError    a second, different value for one decision and signal
     |    +-- ExpiredDecisionError      the decision was closed by reward_timeout
     |    +-- PolicyMismatchError       the policy given is not the stored one
     +-- ClosedError
     |    +-- LedgerClosedError         a call on a closed learner, or one whose store failed
     +-- LedgerError
          +-- StoreLockedError          another learner has the store open for writing (names it)
          +-- ReadOnlyError             a write through a read-only learner
          +-- CorruptStoreError         a store that cannot be read (names the file and record)
          +-- StoreWriteError           the disk refused a write (full, too large): nothing was kept

    UserWarning
     +-- LedgerWarning
          +-- TornRecordWarning         a JSONL store ends in a half-written line (skipped)
"""

from __future__ import annotations

from ..errors import ClosedError, InvalidArgumentError, SpeechBanditError

__all__ = [
    "ConflictingRewardError",
    "CorruptStoreError",
    "ExpiredDecisionError",
    "LedgerClosedError",
    "LedgerError",
    "LedgerWarning",
    "PolicyMismatchError",
    "ReadOnlyError",
    "StoreLockedError",
    "StoreWriteError",
    "TornRecordWarning",
    "UnknownDecisionError",
]


class UnknownDecisionError(InvalidArgumentError):
    """No decision in the store has the given id."""


class ConflictingRewardError(InvalidArgumentError):
    """A decision already has a different value for that reward signal; nothing was stored."""


class ExpiredDecisionError(InvalidArgumentError):
    """The decision was closed by ``reward_timeout``; it accepts no more rewards."""


class PolicyMismatchError(InvalidArgumentError):
    """The policy passed to ``Learner.open`` is configured unlike the stored one."""


class LedgerError(SpeechBanditError):
    """A ledger operation that cannot run in the store's current situation."""


class CorruptStoreError(LedgerError):
    """A store holds a record that cannot be read, or is not a ledger; the message says where."""


class StoreLockedError(LedgerError):
    """Another learner (in this or another process) has the store open for writing."""


class ReadOnlyError(LedgerError):
    """A learner opened with ``readonly=True`` was asked to write."""


class StoreWriteError(LedgerError):
    """The disk refused a write (full, or over a size limit); the store keeps what it had."""


class LedgerClosedError(LedgerError, ClosedError):
    """The learner is closed, or stopped after its store failed to write."""


class LedgerWarning(UserWarning):
    """Base class of the ledger's warnings."""


class TornRecordWarning(LedgerWarning):
    """A JSONL store ends in a line that was never completely written; it is skipped."""
