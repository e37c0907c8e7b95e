"""Errors of the language-model responders, defined in :mod:`speechbandit.errors`.

All carry ``component="responder"`` and ``status_code`` if HTTP gave one::

    AdapterError                   the OpenAI client failed otherwise
     +-- UnavailableError          server unreachable, timed out, 5xx or 429 after the retries
     +-- AuthError                 401/403, or no API key
     +-- RequestRejectedError      any other 4xx: unknown model, rejected role, ...
     +-- ProtocolError             the model answered with no text
    ClosedError                    used after close()
    InvalidArgumentError           history is not a sequence of (role, text) pairs
     +-- UnknownNameError          a verbosity level without an instruction
"""

from __future__ import annotations

from ...errors import _renamed

__all__: list[str] = []

__getattr__ = _renamed(
    __name__,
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
)
