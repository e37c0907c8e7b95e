"""Serve the console with uvicorn, in the foreground or in a thread of the robot's process."""

from __future__ import annotations

import threading
import time
from typing import Any

import attrs

from .._extras import require
from ..errors import InvalidArgumentError, SpeechBanditError

__all__ = ["ServerHandle", "serve", "serve_in_thread"]


def _config(app: Any, host: str, port: int, log_level: str) -> Any:
    uvicorn = require("uvicorn", "console")
    if not isinstance(host, str) or not host:
        raise InvalidArgumentError(f"host must be a non-empty string, got {host!r}")
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise InvalidArgumentError(f"port must be a whole number in 0..65535, got {port!r}")
    if isinstance(app, uvicorn.Config):
        return app
    # No access log: the console audits every request itself, with who and why.
    return uvicorn.Config(app, host=host, port=port, log_level=log_level, access_log=False)


@attrs.define
class ServerHandle:
    """A console served in a background thread: its ``url``; ``stop()`` ends it."""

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

    def __enter__(self) -> ServerHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def serve_in_thread(
    app: Any,
    host: str = "127.0.0.1",
    port: int = 0,
    *,
    log_level: str = "warning",
    timeout: float = 10.0,
) -> ServerHandle:
    """Start uvicorn on ``host:port`` in a daemon thread; return once it accepts connections.

    ``app`` is an ASGI app (from :func:`create_app`) or a ``uvicorn.Config``;
    port 0 picks a free port (see the handle's ``url``).
    """
    uvicorn = require("uvicorn", "console")
    config = _config(app, host, port, log_level)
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


def serve(app: Any, host: str = "127.0.0.1", port: int = 8000, *, log_level: str = "info") -> None:
    """Serve in the foreground until Ctrl-C or SIGTERM."""
    uvicorn = require("uvicorn", "console")
    uvicorn.Server(_config(app, host, port, log_level)).run()
