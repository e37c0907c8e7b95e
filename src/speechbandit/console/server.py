"""Serve the console with uvicorn, in the foreground or in a thread of the robot's process."""

from __future__ import annotations

import ipaddress
import threading
import time
from collections.abc import Sequence
from typing import Any

import attrs

from .._extras import require
from ..checks import check_text, number
from ..closable import Closable
from ..errors import InvalidArgumentError, SpeechBanditError

__all__ = ["ServerHandle", "serve", "serve_in_thread"]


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
) -> Any:
    uvicorn = require("uvicorn", "console")
    check_text("host", host)
    number(integer=True, low=0, high=65535)("port", port)
    proxies = _proxies(trusted_proxies)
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
    )


@attrs.define(eq=False)
class ServerHandle(Closable):
    """A console served in a background thread: its ``url``; ``stop()`` (or ``close()``) ends it."""

    url: str
    _server: Any = attrs.field(repr=False)
    _thread: threading.Thread = attrs.field(repr=False)

    def stop(self, timeout: float = 10.0) -> None:
        """Ask the server to finish its requests and stop; wait for its thread."""
        self._server.should_exit = True
        self._thread.join(timeout)
        if self._thread.is_alive():
            self._server.force_exit = True
            self._thread.join(timeout)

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
) -> ServerHandle:
    """Start uvicorn on ``host:port`` in a daemon thread; return once it accepts connections.

    ``app`` is an ASGI app (from :func:`create_app`) or a ``uvicorn.Config``;
    port 0 picks a free port (see the handle's ``url``). ``trusted_proxies``
    (addresses or networks) are the reverse proxies whose ``X-Forwarded-For``
    and ``X-Forwarded-Proto`` are believed; by default none are.
    """
    uvicorn = require("uvicorn", "console")
    config = _config(app, host, port, log_level, trusted_proxies)
    server = uvicorn.Server(config)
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
            raise SpeechBanditError(
                f"the console could not start on {host}:{port}: "
                + (repr(failure[0]) if failure else "the server stopped")
            )
        if time.monotonic() > deadline:
            server.should_exit = True
            thread.join(timeout)
            raise SpeechBanditError(f"the console did not start on {host}:{port} in time")
        time.sleep(0.01)
    bound = server.servers[0].sockets[0].getsockname()
    shown = f"[{bound[0]}]" if ":" in bound[0] else bound[0]
    return ServerHandle(f"http://{shown}:{bound[1]}", server, thread)


def serve(
    app: Any,
    host: str = "127.0.0.1",
    port: int = 8000,
    *,
    log_level: str = "info",
    trusted_proxies: str | Sequence[str] | None = None,
) -> None:
    """Serve in the foreground until Ctrl-C or SIGTERM (``trusted_proxies``: see
    :func:`serve_in_thread`)."""
    uvicorn = require("uvicorn", "console")
    uvicorn.Server(_config(app, host, port, log_level, trusted_proxies)).run()
