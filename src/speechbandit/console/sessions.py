"""Signed session cookies and the CSRF token derived from them.

A session is ``name.epoch.issued.nonce.mac``: the device, the epoch of its
token (a new token ends old sessions), when it was issued, and an
HMAC-SHA256 over the rest with the device file's key. A signed cookie is
not enough: the session must also be live in the server's
:class:`SessionTable` (its nonce added at login), so log-out ends it for
good, a copied cookie included. The table is kept in a file beside the
device file, so sessions survive a restart of the console. The CSRF token of a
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
import json
import os
import re
import secrets
import threading
import time
from collections.abc import Callable
from pathlib import Path

from ..checks import number
from ..errors import InvalidArgumentError

__all__ = ["SESSION_COOKIE", "SessionSigner", "SessionTable", "sessions_path"]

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

    @staticmethod
    def session_id(cookie: str) -> str:
        """The nonce that names the session of a (verified) cookie in the :class:`SessionTable`."""
        match = _COOKIE.fullmatch(cookie)
        return "" if match is None else match.group(4)

    def csrf(self, cookie: str) -> str:
        """The CSRF token that goes with ``cookie``."""
        return self._mac("csrf", cookie)

    def check_csrf(self, cookie: str, token: object) -> bool:
        """Whether ``token`` is ``cookie``'s CSRF token."""
        return isinstance(token, str) and hmac.compare_digest(
            token.encode("utf-8", "replace"), self.csrf(cookie).encode()
        )


def sessions_path(registry: str | os.PathLike[str]) -> Path:
    """The live-session file beside a device file: ``<devices>.sessions.json``.

    Examples
    --------
    >>> sessions_path("mall.db.console-devices.json").name
    'mall.db.console-devices.json.sessions.json'
    """
    path = Path(registry)
    return path.with_name(path.name + ".sessions.json")


class SessionTable:
    """The live sessions, by nonce: login adds one, log-out revokes it; thread-safe.

    Parameters
    ----------
    path : path, optional
        A JSON file (mode 0600) that keeps the table across restarts, rewritten
        atomically on every login and log-out; None: memory only. An unreadable
        file starts an empty table (every device logs in again).
    clock : callable
        Seconds since the epoch (expiry).

    Examples
    --------
    >>> table = SessionTable(None, clock=lambda: 0.0)
    >>> table.add("n1", "entrance", ttl=60.0)
    >>> table.live("n1", "entrance"), table.live("n1", "other")
    (True, False)
    >>> table.revoke("n1")
    True
    >>> table.live("n1", "entrance")
    False
    """

    def __init__(
        self, path: str | os.PathLike[str] | None, *, clock: Callable[[], float] = time.time
    ) -> None:
        self._path = None if path is None else Path(path)
        self._clock = clock
        self._lock = threading.Lock()
        self._live: dict[str, tuple[str, float]] = {}
        if self._path is not None and self._path.exists():
            try:
                stored = json.loads(self._path.read_text(encoding="utf-8"))
                self._live = {
                    str(nonce): (str(entry[0]), float(entry[1]))
                    for nonce, entry in dict(stored).items()
                }
            except (OSError, ValueError, TypeError, IndexError, KeyError):
                self._live = {}

    def _save(self) -> None:
        if self._path is None:
            return
        from .devices import _write_atomically

        now = self._clock()
        self._live = {n: e for n, e in self._live.items() if e[1] > now}
        document = {nonce: [name, expires] for nonce, (name, expires) in self._live.items()}
        _write_atomically(self._path, json.dumps(document) + "\n")

    def add(self, nonce: str, name: str, *, ttl: float) -> None:
        """A new session of device ``name``, live for ``ttl`` seconds."""
        with self._lock:
            self._live[nonce] = (name, self._clock() + float(ttl))
            self._save()

    def live(self, nonce: str, name: str) -> bool:
        """Whether ``nonce`` is a live, unexpired session of device ``name``."""
        with self._lock:
            entry = self._live.get(nonce)
        return entry is not None and entry[0] == name and entry[1] > self._clock()

    def revoke(self, nonce: str) -> bool:
        """End a session (log-out); True if it was live."""
        with self._lock:
            found = self._live.pop(nonce, None) is not None
            if found:
                self._save()
        return found
