"""Signed session cookies and the CSRF token derived from them.

A session is ``name.epoch.issued.nonce.mac``: the device, the epoch of its
token (a new token ends old sessions), when it was issued, and an
HMAC-SHA256 over the rest with the device file's key. Nothing is kept in
memory, so sessions survive a restart of the console. The CSRF token of a
session is another HMAC of the cookie (a synchronizer token the server can
recompute), sent with every POST in the form field ``csrf``.

Examples
--------
>>> signer = SessionSigner(b"k" * 32, ttl=60.0, clock=lambda: 100.0)
>>> cookie = signer.issue("entrance", "0123456789abcdef")
>>> signer.verify(cookie)
('entrance', '0123456789abcdef')
>>> tampered = cookie[:-1] + ("1" if cookie.endswith("0") else "0")  # one character changed
>>> signer.verify(tampered) is None
True
>>> signer.check_csrf(cookie, signer.csrf(cookie)), signer.check_csrf(cookie, "x")
(True, False)
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import time
from collections.abc import Callable

from ..checks import number
from ..errors import InvalidArgumentError

__all__ = ["SESSION_COOKIE", "SessionSigner"]

#: The session cookie's name.
SESSION_COOKIE = "speechbandit_session"

_COOKIE = re.compile(
    r"([A-Za-z0-9_-]{1,40})\.([0-9a-f]{16})\.([0-9]{1,12})\.([0-9a-f]{32})\.([0-9a-f]{64})"
)


class SessionSigner:
    """Issues and checks session cookies signed with ``secret``, valid ``ttl`` seconds."""

    def __init__(
        self,
        secret: bytes,
        *,
        ttl: float = 7 * 24 * 3600.0,
        clock: Callable[[], float] = time.time,
    ) -> None:
        if not isinstance(secret, bytes) or len(secret) < 16:
            raise InvalidArgumentError("a session secret must be at least 16 bytes")
        self._secret = secret
        self.ttl = number(low=0, low_open=True)("ttl", ttl)
        self._clock = clock

    def _mac(self, purpose: str, text: str) -> str:
        return hmac.new(self._secret, f"{purpose}:{text}".encode(), hashlib.sha256).hexdigest()

    def issue(self, name: str, epoch: str) -> str:
        """A new session cookie for device ``name`` whose token has ``epoch``."""
        body = f"{name}.{epoch}.{int(self._clock())}.{secrets.token_hex(16)}"
        return f"{body}.{self._mac('session', body)}"

    def verify(self, cookie: object) -> tuple[str, str] | None:
        """``(name, epoch)`` of a valid, unexpired cookie, else None."""
        if not isinstance(cookie, str):
            return None
        match = _COOKIE.fullmatch(cookie)
        if match is None:
            return None
        name, epoch, issued, _nonce, mac = match.groups()
        body = cookie[: -len(mac) - 1]
        if not hmac.compare_digest(mac, self._mac("session", body)):
            return None
        age = self._clock() - int(issued)
        if not -60.0 <= age <= self.ttl:
            return None
        return name, epoch

    def csrf(self, cookie: str) -> str:
        """The CSRF token that goes with ``cookie``."""
        return self._mac("csrf", cookie)

    def check_csrf(self, cookie: str, token: object) -> bool:
        """Whether ``token`` is ``cookie``'s CSRF token."""
        return isinstance(token, str) and hmac.compare_digest(
            token.encode("utf-8", "replace"), self.csrf(cookie).encode()
        )
