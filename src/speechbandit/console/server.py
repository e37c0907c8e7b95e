"""Serve the console with uvicorn, in the foreground or in a thread of the robot's process.

The server is guarded (:class:`ServerLimits`): a connection must deliver its
request's headers within ``header_timeout`` seconds (after connecting, and
again after each response on a kept-alive connection) and its body within
``body_timeout`` seconds more, or it is closed; one client address holds at
most ``per_client`` connections and the server at most ``connections`` (one
beyond either is closed at once); the server's and the console's log lines
are held to a burst of ``log_burst``, then ``log_rate`` per second, per
logger (the next line let through says how many were dropped). So one client
holding many half-open connections (slowloris) neither locks another out nor
fills the disk with its log.
"""

from __future__ import annotations

import ipaddress
import logging
import threading
import time
from collections.abc import Sequence
from typing import Any

import attrs

from .._extras import require
from ..checks import check_text, number
from ..closable import Closable
from ..errors import InvalidArgumentError, SpeechBanditError

__all__ = ["ServerHandle", "ServerLimits", "serve", "serve_in_thread"]
_SECONDS = number(low=0, low_open=True, high=3600)
_COUNT = number(integer=True, low=1, high=1_000_000)


def _header_timeout(value: object) -> float:
    return float(_SECONDS("header_timeout", value))


def _body_timeout(value: object) -> float:
    return float(_SECONDS("body_timeout", value))


def _log_rate(value: object) -> float:
    return float(_SECONDS("log_rate", value))


def _per_client(value: object) -> int:
    return int(_COUNT("per_client", value))


def _connections(value: object) -> int:
    return int(_COUNT("connections", value))


def _log_burst(value: object) -> int:
    return int(_COUNT("log_burst", value))


@attrs.frozen
class ServerLimits:
    """How long a client may take and how many connections it may hold (see the module)."""

    #: Seconds from connecting (or from the last response) to a request's complete headers.
    header_timeout: float = attrs.field(default=10.0, converter=_header_timeout)
    #: Seconds from the headers to the end of the request's body.
    body_timeout: float = attrs.field(default=10.0, converter=_body_timeout)
    #: Connections one client address may hold at once.
    per_client: int = attrs.field(default=32, converter=_per_client)
    #: Connections the server holds at once, from every client.
    connections: int = attrs.field(default=512, converter=_connections)
    #: Log lines let through at once, per logger, then ``log_rate`` per second.
    log_burst: int = attrs.field(default=20, converter=_log_burst)
    log_rate: float = attrs.field(default=1.0, converter=_log_rate)


class _LogBudget(logging.Filter):
    """Lets a burst of records through, then ``rate`` per second; counts what it drops."""

    def __init__(self, burst: int, rate: float) -> None:
        super().__init__("speechbandit-console-budget")
        self.burst = float(burst)
        self.rate = rate
        self.tokens = float(burst)
        self.stamp = time.monotonic()
        self.dropped = 0
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        with self._lock:
            now = time.monotonic()
            self.tokens = min(self.burst, self.tokens + (now - self.stamp) * self.rate)
            self.stamp = now
            if self.tokens < 1.0:
                self.dropped += 1
                return False
            self.tokens -= 1.0
            dropped, self.dropped = self.dropped, 0
        if dropped:
            record.msg = f"{record.getMessage()} ({dropped} log lines dropped before this one)"
            record.args = None
        return True


_LOGGERS = ("uvicorn.error", "speechbandit.console")


def _limit_logs(limits: ServerLimits) -> list[tuple[logging.Logger, _LogBudget]]:
    """A log budget on the server's and the console's loggers, until :func:`_unlimit_logs`."""
    installed = []
    for name in _LOGGERS:
        target = logging.getLogger(name)
        budget = _LogBudget(limits.log_burst, limits.log_rate)
        target.addFilter(budget)
        installed.append((target, budget))
    return installed


def _unlimit_logs(installed: list[tuple[logging.Logger, _LogBudget]]) -> None:
    for target, budget in installed:
        target.removeFilter(budget)


class _Guard:
    """The connection counts per client address and in all, shared by every connection."""

    def __init__(self, limits: ServerLimits) -> None:
        self.limits = limits
        self.per_client: dict[str, int] = {}
        self.total = 0
        self.logger = logging.getLogger("speechbandit.console")

    def admit(self, peer: str) -> bool:
        # Called on the event loop's thread only: no lock needed.
        held = self.per_client.get(peer, 0)
        if held >= self.limits.per_client:
            self.logger.warning("refused a connection from %s: it holds %d already", peer, held)
            return False
        if self.total >= self.limits.connections:
            self.logger.warning("refused a connection from %s: %d open", peer, self.total)
            return False
        self.per_client[peer] = held + 1
        self.total += 1
        return True

    def release(self, peer: str) -> None:
        left = self.per_client.get(peer, 1) - 1
        if left > 0:
            self.per_client[peer] = left
        else:
            self.per_client.pop(peer, None)
        self.total -= 1


def _guarded_protocol(guard: _Guard) -> Any:
    """uvicorn's h11 protocol with header and body timeouts and the connection caps."""
    from uvicorn.protocols.http.h11_impl import H11Protocol

    class GuardedH11Protocol(H11Protocol):
        _admitted = False
        _timer: Any = None
        _peer = "unknown"

        def connection_made(self, transport: Any) -> None:
            super().connection_made(transport)
            self._peer = str(self.client[0]) if self.client else "unknown"
            if not guard.admit(self._peer):
                transport.abort()
                return
            self._admitted = True
            self._expect_headers()

        def _expect_headers(self) -> None:
            self._cancel_timer()
            self._timer = self.loop.call_later(
                guard.limits.header_timeout, self._expired, None, "headers"
            )

        def _cancel_timer(self) -> None:
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None

        def _expired(self, cycle: Any, what: str) -> None:
            self._timer = None
            if self.transport.is_closing():
                return
            if what == "headers" and not (self.cycle is None or self.cycle.response_complete):
                return  # a request is under way
            if what == "body" and (self.cycle is not cycle or not cycle.more_body):
                return
            guard.logger.warning("closed a connection from %s: its %s were late", self._peer, what)
            if self.cycle is not None and not self.cycle.response_complete:
                self.cycle.disconnected = True
                self.cycle.message_event.set()
            self.transport.close()

        def handle_events(self) -> None:
            before = self.cycle
            super().handle_events()
            cycle = self.cycle
            if cycle is not None and cycle is not before and self._admitted:
                self._cancel_timer()  # the headers are in
                if cycle.more_body:
                    self._timer = self.loop.call_later(
                        guard.limits.body_timeout, self._expired, cycle, "body"
                    )

        def on_response_complete(self) -> None:
            super().on_response_complete()
            if self._admitted and not self.transport.is_closing():
                self._expect_headers()  # the next request on this connection

        def connection_lost(self, exc: Exception | None) -> None:
            self._cancel_timer()
            if self._admitted:
                self._admitted = False
                guard.release(self._peer)
            super().connection_lost(exc)

    return GuardedH11Protocol


def _proxies(trusted_proxies: str | Sequence[str] | None) -> list[str]:
    if trusted_proxies is None:
        return []
    listed = [trusted_proxies] if isinstance(trusted_proxies, str) else trusted_proxies
    if not isinstance(listed, Sequence):
        raise InvalidArgumentError(
            f"trusted_proxies must be addresses (a string or a list), got {trusted_proxies!r}"
        )
    proxies = [check_text("a trusted proxy", proxy).strip() for proxy in listed]
    for proxy in proxies:
        try:
            ipaddress.ip_network(proxy, strict=False)
        except ValueError:
            raise InvalidArgumentError(
                f"a trusted proxy is an IP address or network (127.0.0.1, 10.0.0.0/8), "
                f"got {proxy!r}"
            ) from None
    return proxies


def _config(
    app: Any,
    host: str,
    port: int,
    log_level: str,
    trusted_proxies: str | Sequence[str] | None = None,
    limits: ServerLimits | None = None,
) -> Any:
    uvicorn = require("uvicorn", "console")
    check_text("host", host)
    number(integer=True, low=0, high=65535)("port", port)
    proxies = _proxies(trusted_proxies)
    if limits is not None and not isinstance(limits, ServerLimits):
        raise InvalidArgumentError(f"limits must be ServerLimits, got {limits!r}")
    chosen = ServerLimits() if limits is None else limits
    if isinstance(app, uvicorn.Config):
        return app
    # No access log: the console audits every request itself, with who and why.
    # X-Forwarded-For/-Proto are believed only from the proxies named here (uvicorn
    # would believe them from 127.0.0.1 by default: anyone on the machine could
    # then pose as any address and slip past the per-address limits).
    return uvicorn.Config(
        app,
        host=host,
        port=port,
        log_level=log_level,
        access_log=False,
        proxy_headers=bool(proxies),
        forwarded_allow_ips=proxies or "",
        http=_guarded_protocol(_Guard(chosen)),
        timeout_keep_alive=min(5.0, chosen.header_timeout),
    )


@attrs.define(eq=False)
class ServerHandle(Closable):
    """A console served in a background thread: its ``url``; ``stop()`` (or ``close()``) ends it."""

    url: str
    _server: Any = attrs.field(repr=False)
    _thread: threading.Thread = attrs.field(repr=False)
    _budgets: list[Any] = attrs.field(factory=list, repr=False)

    def stop(self, timeout: float = 10.0) -> None:
        """Ask the server to finish its requests and stop; wait for its thread."""
        self._server.should_exit = True
        self._thread.join(timeout)
        if self._thread.is_alive():
            self._server.force_exit = True
            self._thread.join(timeout)
        _unlimit_logs(self._budgets)
        self._budgets.clear()

    def close(self) -> None:
        """The same as :meth:`stop`; calling it again does nothing."""
        self.stop()


def serve_in_thread(
    app: Any,
    host: str = "127.0.0.1",
    port: int = 0,
    *,
    log_level: str = "warning",
    timeout: float = 10.0,
    trusted_proxies: str | Sequence[str] | None = None,
    limits: ServerLimits | None = None,
) -> ServerHandle:
    """Start uvicorn on ``host:port`` in a daemon thread; return once it accepts connections.

    ``app`` is an ASGI app (from :func:`create_app`) or a ``uvicorn.Config``;
    port 0 picks a free port (see the handle's ``url``). ``trusted_proxies``
    (addresses or networks) are the reverse proxies whose ``X-Forwarded-For``
    and ``X-Forwarded-Proto`` are believed; by default none are. ``limits``:
    the timeouts, connection caps and log budget (:class:`ServerLimits` ()).
    """
    uvicorn = require("uvicorn", "console")
    config = _config(app, host, port, log_level, trusted_proxies, limits)
    server = uvicorn.Server(config)
    budgets = _limit_logs(ServerLimits() if limits is None else limits)
    failure: list[BaseException] = []

    def run() -> None:
        try:
            server.run()
        except BaseException as exc:  # noqa: B036 - reported to the caller below
            failure.append(exc)

    thread = threading.Thread(target=run, name="speechbandit-console", daemon=True)
    thread.start()
    deadline = time.monotonic() + timeout
    while not server.started:
        if failure or not thread.is_alive():
            _unlimit_logs(budgets)
            raise SpeechBanditError(
                f"the console could not start on {host}:{port}: "
                + (repr(failure[0]) if failure else "the server stopped")
            )
        if time.monotonic() > deadline:
            server.should_exit = True
            thread.join(timeout)
            _unlimit_logs(budgets)
            raise SpeechBanditError(f"the console did not start on {host}:{port} in time")
        time.sleep(0.01)
    bound = server.servers[0].sockets[0].getsockname()
    shown = f"[{bound[0]}]" if ":" in bound[0] else bound[0]
    return ServerHandle(f"http://{shown}:{bound[1]}", server, thread, budgets)


def serve(
    app: Any,
    host: str = "127.0.0.1",
    port: int = 8000,
    *,
    log_level: str = "info",
    trusted_proxies: str | Sequence[str] | None = None,
    limits: ServerLimits | None = None,
) -> None:
    """Serve in the foreground until Ctrl-C or SIGTERM (``trusted_proxies``, ``limits``: see
    :func:`serve_in_thread`)."""
    uvicorn = require("uvicorn", "console")
    config = _config(app, host, port, log_level, trusted_proxies, limits)
    budgets = _limit_logs(ServerLimits() if limits is None else limits)
    try:
        uvicorn.Server(config).run()
    finally:
        _unlimit_logs(budgets)
