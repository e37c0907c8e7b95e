"""Exceptions raised by speechbandit: one tree, drawn here.

Each layer defines its own classes in its own ``errors.py`` (the ledger in
:mod:`speechbandit.ledger.errors`, the Sota driver in
:mod:`speechbandit.adapters.sota.errors`, ...); this page shows them all, so
you can see at a glance which one to catch::

    SpeechBanditError                    everything speechbandit raises
     +-- InvalidArgumentError (ValueError)  a call was given a value it cannot take; nothing changed
     |    +-- UnknownArmError              an arm or arm name the policy does not have
     |    +-- InvalidRewardError           a reward that is not a finite number in [0, 1]
     |    +-- StateFormatError             a stored policy (to_dict output) that cannot be read
     |    +-- ConfigError                  robot.toml or sweep.toml: names the file, table and key
     |    +-- ContextError                 a context variable or level its ContextSpec lacks
     |    +-- ledger: UnknownDecisionError, ConflictingRewardError, ExpiredDecisionError,
     |    |           PolicyMismatchError
     |    +-- robot: RobotBusyError, UndecidedError
     |    +-- PendingSignalsError          a composite reward asked before its signals came
     |    +-- analysis: InteractionTableError
     |    +-- adapters: InvalidSpeakingRateError, UnknownRateError, InvalidAudioError,
     |    |             InvalidHistoryError, UnknownVerbosityError, SotaArgumentError
     |    +-- console: DeviceError, DeviceFileError
     +-- ClosedError                      a call on something already closed
     |    +-- LedgerClosedError (also a LedgerError), EncounterClosedError, RobotClosedError,
     |        SynthesizerClosedError, ResponderClosedError, SotaClosedError
     +-- LedgerError                      the store: locked, read-only, damaged, disk full
     |    +-- StoreLockedError             another learner writes that file (names the process)
     |    +-- ReadOnlyError                a write through a read-only learner
     |    +-- CorruptStoreError            not a ledger, or damaged (names the file and record)
     |    +-- StoreWriteError              the disk refused a write (full); nothing was kept
     +-- SchedulerError                   sim: a sweep's Dask cluster cannot be started or reached
     +-- AdapterError                     a robot, speech or language backend failed
     |    +-- SotaError, SynthesisError, ResponderError, AudioPlaybackError
     +-- MissingExtraError (ImportError)  an optional dependency is missing; names the extra
     +-- testing: ConformanceError (AssertionError)  a check_* found a broken law

Every error about bad input is a :class:`ValueError`, so code that already
guards numeric work with ``except ValueError`` keeps working; a closed object
or a failing store is not bad input, so :class:`ClosedError` and
:class:`~speechbandit.ledger.LedgerError` are not.
"""

from __future__ import annotations

__all__ = [
    "AdapterError",
    "ClosedError",
    "ContextError",
    "InvalidArgumentError",
    "InvalidRewardError",
    "MissingExtraError",
    "PendingSignalsError",
    "SpeechBanditError",
    "StateFormatError",
    "UnknownArmError",
]


class SpeechBanditError(Exception):
    """Base class of every exception raised by speechbandit."""


class InvalidArgumentError(SpeechBanditError, ValueError):
    """A public call was given a value it cannot accept; nothing was changed."""


class UnknownArmError(InvalidArgumentError):
    """An arm, or an arm name, is not one of the policy's arms."""


class InvalidRewardError(InvalidArgumentError):
    """A reward is not a finite number in [0, 1]."""


class StateFormatError(InvalidArgumentError):
    """A serialised policy (``to_dict`` output) is malformed or of an unknown version."""


class ContextError(InvalidArgumentError):
    """A context names a variable, or a level, that its ContextSpec does not declare."""


class PendingSignalsError(InvalidArgumentError):
    """A composite reward that waits for its signals was asked before they all came."""


class ClosedError(SpeechBanditError):
    """A call on an object that has been closed (a learner, a robot, an adapter)."""


class MissingExtraError(SpeechBanditError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class AdapterError(SpeechBanditError):
    """A robot, speech or language backend failed; adapters raise subclasses of this."""
