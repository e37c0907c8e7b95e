"""The decision ledger's exceptions and warnings, defined in :mod:`speechbandit.errors`.

The ledger raises :class:`~speechbandit.errors.LedgerError` and its subclasses
(a locked, read-only, damaged or full store), a
:class:`~speechbandit.errors.ClosedError` with ``component="ledger"``, and
for bad calls :class:`~speechbandit.errors.UnknownNameError` (no decision has
that id) and :class:`~speechbandit.errors.InvalidStateError` (a conflicting
reward, an expired decision, another stored policy).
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

__all__ = [
    "CorruptStoreError",
    "LedgerError",
    "LedgerWarning",
    "LegacyStoreError",
    "ReadOnlyError",
    "StoreLockedError",
    "StoreWriteError",
    "TornRecordWarning",
]

__getattr__ = _renamed(
    __name__,
    "ConflictingRewardError",
    "ExpiredDecisionError",
    "LedgerClosedError",
    "PolicyMismatchError",
    "UnknownDecisionError",
)
