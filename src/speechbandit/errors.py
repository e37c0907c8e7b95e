"""Exceptions and warnings raised by speechbandit: one tree, split by cause.

Every class lives here (httpx ``_exceptions.py``); the component that failed
(``"ledger"``, ``"fleet"``, ``"sota"``, ``"synthesizer"``, ``"responder"``,
...) is an attribute of the error, not a class of its own, so you catch the
*cause* and read the component if you need it::

    SpeechBanditError                  everything speechbandit raises
     +-- InvalidArgumentError (ValueError)  a value a call cannot take; nothing changed
     |    +-- UnknownNameError         a name or id that is not there (decision, rate, gesture)
     |    |    +-- UnknownArmError     an arm or arm name the policy does not have
     |    +-- InvalidRewardError       a reward that is not a finite number in [0, 1]
     |    +-- ContextError             a context variable or level its ContextSpec lacks
     |    +-- InvalidDataError         data read in (a row, a file, a stream entry, a WAV)
     |    |    +-- StateFormatError    a stored policy (to_dict output) that cannot be read
     |    |    +-- ConfigError         robot.toml or sweep.toml: names the file, table and key
     |    +-- InvalidStateError        a call the object's state refuses: busy, undecided,
     |                                 expired, a conflicting reward, another stored policy
     +-- ClosedError                  a call on something closed (``component`` says what)
     +-- LedgerError                  the store: locked, read-only, damaged, disk full
     |    +-- StoreLockedError         another learner writes that file (names the process)
     |    +-- ReadOnlyError            a write through a read-only learner
     |    +-- CorruptStoreError        not a ledger, or damaged (names the file and record)
     |    |    +-- LegacyStoreError    a speechbandit 0.1 store (names the upgrade command)
     |    +-- StoreWriteError          the disk refused a write (full); nothing was kept
     +-- AdapterError                 a backend failed: robot, speech, language model, Redis, Dask
     |    +-- UnavailableError         cannot be reached or started now: down, timed out, 5xx
     |    +-- AuthError                credentials missing or refused
     |    +-- RequestRejectedError     the backend refused the request (``code`` says why)
     |    +-- ProtocolError            the backend answered something we cannot read
     |         +-- UnsupportedVersionError  no protocol version both sides speak
     +-- MissingExtraError (ImportError)  an optional dependency is missing; names the extra
     +-- ConformanceError (AssertionError)  a testing check_* found a broken law
     +-- Refused                      the console turned a request down (HTTP status, reason)
    Skip (Exception)                   a testing law that does not apply to its subject

    LedgerWarning (UserWarning)        the ledger read past something
     +-- TornRecordWarning            a JSONL store ends in a half-written line (skipped)
    DroppedCommandWarning (RuntimeWarning)  on_failure="drop": a robot command was given up

Every error about bad input is a :class:`ValueError`, so code that already
guards numeric work with ``except ValueError`` keeps working; a closed object,
a failing store or a failing backend is not bad input, so :class:`ClosedError`,
:class:`LedgerError` and :class:`AdapterError` are not. A test
(tests/test_errors_tree.py) fails on a class that is not drawn here.

The component classes of speechbandit 0.1 (``FleetAuthError``,
``LedgerClosedError``, ``SotaLinkError``, ...) are still importable from their
old modules for one release: each is the class above that replaced it, and
using the old name warns with a :class:`DeprecationWarning`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING, Final

if TYPE_CHECKING:
    from .testing.report import ConformanceReport

__all__ = [
    "AdapterError",
    "AuthError",
    "ClosedError",
    "ConfigError",
    "ConformanceError",
    "ContextError",
    "CorruptStoreError",
    "DroppedCommandWarning",
    "InvalidArgumentError",
    "InvalidDataError",
    "InvalidRewardError",
    "InvalidStateError",
    "LedgerError",
    "LedgerWarning",
    "LegacyStoreError",
    "MissingExtraError",
    "ProtocolError",
    "ReadOnlyError",
    "Refused",
    "RequestRejectedError",
    "Skip",
    "SpeechBanditError",
    "StateFormatError",
    "StoreLockedError",
    "StoreWriteError",
    "TornRecordWarning",
    "UnavailableError",
    "UnknownArmError",
    "UnknownNameError",
    "UnsupportedVersionError",
]


class SpeechBanditError(Exception):
    """Base class of every exception raised by speechbandit."""


class InvalidArgumentError(SpeechBanditError, ValueError):
    """A public call was given a value it cannot accept; nothing was changed."""


class UnknownNameError(InvalidArgumentError):
    """A name or id that is not there: a decision id, a rate level, a verbosity, a gesture."""


class UnknownArmError(UnknownNameError):
    """An arm, or an arm name, is not one of the policy's arms."""


class InvalidRewardError(InvalidArgumentError):
    """A reward is not a finite number in [0, 1]."""


class ContextError(InvalidArgumentError):
    """A context names a variable, or a level, that its ContextSpec does not declare."""


class InvalidDataError(InvalidArgumentError):
    """Data read in (a table row, a device file, a fleet stream entry, a WAV) is malformed.

    The message says where: the file, the row and column, or the entry.
    """


class StateFormatError(InvalidDataError):
    """A serialised policy (``to_dict`` output) is malformed or of an unknown version."""


class ConfigError(InvalidDataError):
    """A ``robot.toml`` or ``sweep.toml`` that cannot be used; names the file, table and key."""


class InvalidStateError(InvalidArgumentError):
    """A well-formed call that the object's current state refuses; nothing was changed.

    A robot already in an encounter, a style not decided yet, a reward whose
    signals have not all come, a decision closed by ``reward_timeout``, a
    second different value for one decision and signal, or a policy
    configured unlike the stored one.
    """


class ClosedError(SpeechBanditError):
    """A call on an object that has been closed.

    Parameters
    ----------
    message : str
        What was called.
    component : str, optional
        What is closed: ``"ledger"``, ``"robot"``, ``"encounter"``, ``"sota"``,
        ``"synthesizer"``, ``"responder"``.

    Examples
    --------
    >>> error = ClosedError("the learner is closed", component="ledger")
    >>> error.component, str(error)
    ('ledger', 'the learner is closed')
    """

    def __init__(self, message: str, *, component: str | None = None) -> None:
        super().__init__(message)
        self.component = component


class LedgerError(SpeechBanditError):
    """A ledger operation that cannot run in the store's current situation."""


class StoreLockedError(LedgerError):
    """Another learner (in this or another process) has the store open for writing."""


class ReadOnlyError(LedgerError):
    """A learner opened with ``readonly=True`` was asked to write."""


class CorruptStoreError(LedgerError):
    """A store holds a record that cannot be read, or is not a ledger; the message says where."""


class LegacyStoreError(CorruptStoreError):
    """A store written by speechbandit 0.1; ``speechbandit ledger upgrade OLD NEW`` converts it."""


class StoreWriteError(LedgerError):
    """The disk refused a write (full, or over a size limit); the store keeps what it had."""


class AdapterError(SpeechBanditError):
    """A backend failed: the robot, a synthesizer, a language model, Redis, a Dask cluster.

    Parameters
    ----------
    message : str
        What failed.
    component : str, optional
        Which backend: ``"sota"``, ``"synthesizer"``, ``"responder"``,
        ``"fleet"``, ``"audio"``, ``"scheduler"``.
    status_code : int, optional
        The HTTP status of the server's last answer, if there was one.

    Examples
    --------
    >>> error = UnavailableError("Redis is down", component="fleet")
    >>> isinstance(error, AdapterError), error.component, error.status_code
    (True, 'fleet', None)
    """

    def __init__(
        self, message: str, *, component: str | None = None, status_code: int | None = None
    ) -> None:
        super().__init__(message)
        self.component = component
        self.status_code = status_code


class UnavailableError(AdapterError):
    """The backend cannot be reached or started now: down, not installed, timed out, 5xx, 429."""


class AuthError(AdapterError):
    """The backend has no credentials, or refused the ones given (401, 403)."""


class RequestRejectedError(AdapterError):
    """The backend refused the request itself (an unknown model or voice, a Sota ``ERR``).

    ``code`` is the backend's own reason, if it gave one (the Sota bridge's
    :class:`~speechbandit.adapters.sota.protocol.ErrorCode`); ``detail`` its words.
    """

    def __init__(
        self,
        message: str,
        *,
        component: str | None = None,
        status_code: int | None = None,
        code: int | None = None,
        detail: str | None = None,
    ) -> None:
        super().__init__(message, component=component, status_code=status_code)
        self.code = code
        self.detail = message if detail is None else detail


class ProtocolError(AdapterError):
    """The backend answered something this side cannot read (or nothing, where text was due)."""


class UnsupportedVersionError(ProtocolError):
    """The version handshake found no protocol version both sides speak."""


class MissingExtraError(SpeechBanditError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class ConformanceError(SpeechBanditError, AssertionError):
    """An implementation broke at least one law of a ``check_*`` function.

    An :class:`AssertionError`, so pytest reports it as a failed test; the
    message lists every broken law with the smallest counterexample found, and
    :attr:`report` holds the whole :class:`~speechbandit.testing.ConformanceReport`.
    """

    def __init__(self, report: ConformanceReport) -> None:
        super().__init__(str(report))
        self.report = report


class Refused(SpeechBanditError):
    """A request the console refused: ``status`` is the HTTP status, ``reason`` says why.

    Examples
    --------
    >>> error = Refused(409, "already voted")
    >>> error.status, error.reason, str(error)
    (409, 'already voted', '409: already voted')
    """

    def __init__(self, status: int, reason: str) -> None:
        super().__init__(f"{status}: {reason}")
        self.status = status
        self.reason = reason


class Skip(Exception):  # noqa: N818 - a signal to the law runner, not an error
    """Raised by a testing law that does not apply to its subject; the message says why."""


class LedgerWarning(UserWarning):
    """Base class of the ledger's warnings."""


class TornRecordWarning(LedgerWarning):
    """A JSONL store ends in a line that was never completely written; it is skipped."""


class DroppedCommandWarning(RuntimeWarning):
    """A robot command was dropped because the robot failed and ``on_failure="drop"``."""


#: The classes of speechbandit 0.1 that this tree replaced: old name -> new name.
_RENAMED: Final[dict[str, str]] = {
    "AudioPlaybackError": "AdapterError",
    "ConflictingRewardError": "InvalidStateError",
    "DeviceError": "InvalidArgumentError",
    "DeviceFileError": "InvalidDataError",
    "EmptyResponseError": "ProtocolError",
    "EncounterClosedError": "ClosedError",
    "ExpiredDecisionError": "InvalidStateError",
    "FleetAuthError": "AuthError",
    "FleetEventError": "InvalidDataError",
    "FleetUnavailableError": "UnavailableError",
    "InteractionTableError": "InvalidDataError",
    "InvalidAudioError": "InvalidDataError",
    "InvalidHistoryError": "InvalidArgumentError",
    "InvalidSpeakingRateError": "InvalidArgumentError",
    "LedgerClosedError": "ClosedError",
    "PendingSignalsError": "InvalidStateError",
    "PolicyMismatchError": "InvalidStateError",
    "ResponderAuthError": "AuthError",
    "ResponderClosedError": "ClosedError",
    "ResponderError": "AdapterError",
    "ResponderRateLimitError": "UnavailableError",
    "ResponderRequestError": "RequestRejectedError",
    "ResponderTimeoutError": "UnavailableError",
    "ResponderUnavailableError": "UnavailableError",
    "RobotBusyError": "InvalidStateError",
    "RobotClosedError": "ClosedError",
    "SchedulerError": "UnavailableError",
    "SotaArgumentError": "InvalidArgumentError",
    "SotaClosedError": "ClosedError",
    "SotaCommandError": "RequestRejectedError",
    "SotaDroppedWarning": "DroppedCommandWarning",
    "SotaError": "AdapterError",
    "SotaLinkError": "UnavailableError",
    "SotaProtocolError": "ProtocolError",
    "SotaTimeoutError": "UnavailableError",
    "SotaVersionError": "UnsupportedVersionError",
    "SynthesisError": "AdapterError",
    "SynthesisRejectedError": "RequestRejectedError",
    "SynthesizerAuthError": "AuthError",
    "SynthesizerClosedError": "ClosedError",
    "SynthesizerNotFoundError": "UnavailableError",
    "SynthesizerUnavailableError": "UnavailableError",
    "UndecidedError": "InvalidStateError",
    "UnknownDecisionError": "UnknownNameError",
    "UnknownGestureError": "UnknownNameError",
    "UnknownRateError": "UnknownNameError",
    "UnknownVerbosityError": "UnknownNameError",
    "WireError": "RequestRejectedError",
}


def _renamed(module: str, *old_names: str) -> Callable[[str], type[BaseException]]:
    """A module ``__getattr__`` serving ``old_names`` as their new classes, with a warning.

    Each component module that offered an old class keeps offering it for one
    release: ``__getattr__ = _renamed(__name__, "FleetAuthError")`` there makes
    ``speechbandit.fleet.FleetAuthError`` the :class:`AuthError` it became, and
    ``except FleetAuthError`` keeps catching it.

    Examples
    --------
    >>> import warnings
    >>> lookup = _renamed("speechbandit.fleet", "FleetAuthError")
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     lookup("FleetAuthError") is AuthError
    True
    >>> caught[0].category.__name__
    'DeprecationWarning'
    """
    unknown = set(old_names) - set(_RENAMED)
    if unknown:
        raise InvalidArgumentError(f"not a renamed exception: {sorted(unknown)}")
    offered = frozenset(old_names)

    def __getattr__(name: str) -> type[BaseException]:
        if name not in offered:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        new = _RENAMED[name]
        warnings.warn(
            f"{module}.{name} is deprecated and will be removed in the next release:"
            f" it is speechbandit.errors.{new} now",
            DeprecationWarning,
            stacklevel=2,
        )
        cls: type[BaseException] = globals()[new]
        return cls

    return __getattr__


__getattr__ = _renamed(__name__, "PendingSignalsError")
