"""Errors of the language-model responders.

::

    AdapterError
    └── ResponderError                 a responder failed; ``status_code`` if HTTP gave one
        ├── ResponderClosedError       used after close()
        ├── ResponderUnavailableError  server unreachable, or a 5xx after the retries
        │   └── ResponderTimeoutError  no answer within the timeout, after the retries
        ├── ResponderRateLimitError    429 after the retries
        ├── ResponderAuthError         401/403, or no API key
        ├── ResponderRequestError      any other 4xx: unknown model, rejected role, ...
        └── EmptyResponseError         the model answered with no text
    InvalidArgumentError
    ├── InvalidHistoryError            history is not a sequence of (role, text) pairs
    └── UnknownVerbosityError          a verbosity level without an instruction
"""

from __future__ import annotations

from ...errors import AdapterError, ClosedError, InvalidArgumentError

__all__ = [
    "EmptyResponseError",
    "InvalidHistoryError",
    "ResponderAuthError",
    "ResponderClosedError",
    "ResponderError",
    "ResponderRateLimitError",
    "ResponderRequestError",
    "ResponderTimeoutError",
    "ResponderUnavailableError",
    "UnknownVerbosityError",
]


class ResponderError(AdapterError):
    """A responder could not produce a reply.

    Parameters
    ----------
    message : str
        What failed.
    status_code : int, optional
        The HTTP status of the server's last answer, if there was one.
    """

    def __init__(self, message: str, *, status_code: int | None = None) -> None:
        super().__init__(message)
        self.status_code = status_code


class ResponderClosedError(ResponderError, ClosedError):
    """A responder was used after :meth:`close`."""


class ResponderUnavailableError(ResponderError):
    """The server could not be reached, or kept failing (5xx) through every retry."""


class ResponderTimeoutError(ResponderUnavailableError):
    """The server did not answer within the timeout, on any attempt."""


class ResponderRateLimitError(ResponderError):
    """The server kept answering 429 (too many requests) through every retry."""


class ResponderAuthError(ResponderError):
    """The API key is missing or was refused (401, 403)."""


class ResponderRequestError(ResponderError):
    """The server refused the request itself (an unknown model, a role it rejects, ...)."""


class EmptyResponseError(ResponderError):
    """The model's answer held no text."""


class InvalidHistoryError(InvalidArgumentError):
    """A history is not a sequence of ``(role, text)`` pairs with role user or assistant."""


class UnknownVerbosityError(InvalidArgumentError):
    """A verbosity level has no instruction (or no template)."""
