"""A loopback JSON HTTP server for testing clients of web APIs (OpenAI, Google TTS) for real.

The real client library talks HTTP to 127.0.0.1; the server records every
request and answers from a queue of :class:`StubReply` values, or from a
``respond(request)`` function once the queue is empty.

Examples
--------
>>> import json, urllib.request
>>> from speechbandit.testing.http import StubReply, StubServer
>>> with StubServer(lambda request: StubReply(200, {"echo": request.body})) as server:
...     server.replies.append(StubReply(503, {"error": "busy"}, delay=0.0))
...     ask = lambda: urllib.request.urlopen(urllib.request.Request(
...         server.url("/v1/x"), data=b'{"a": 1}', method="POST"))
...     try:
...         ask()
...     except urllib.error.HTTPError as exc:
...         print(exc.code)
...     print(json.load(ask()))
...     print(server.requests[0].path, server.requests[1].body)
503
{'echo': {'a': 1}}
/v1/x {'a': 1}
"""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Mapping
from email.message import Message
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import attrs

from ..closable import Closable

__all__ = ["StubReply", "StubRequest", "StubServer"]


@attrs.frozen
class StubRequest:
    """One request the server received: its body parsed as JSON (None if empty)."""

    method: str
    path: str
    #: The request's headers, looked up case-insensitively (``headers.get("Authorization")``).
    headers: Message
    body: Any


@attrs.frozen
class StubReply:
    """What to answer: an HTTP status, a JSON body, extra headers, and a delay first.

    A delay is cut short, with no answer at all, when the server closes.
    """

    status: int = 200
    body: Any = attrs.field(factory=dict)
    headers: Mapping[str, str] = attrs.field(factory=dict)
    delay: float = 0.0


def _not_found(request: StubRequest) -> StubReply:
    return StubReply(404, {"error": {"message": f"no route {request.path}"}})


class StubServer(Closable):
    """A threaded HTTP/1.1 server on 127.0.0.1 (a free port) answering JSON.

    Parameters
    ----------
    respond
        ``respond(request) -> StubReply`` for requests the :attr:`replies`
        queue does not answer; by default 404.
    """

    def __init__(self, respond: Callable[[StubRequest], StubReply] | None = None) -> None:
        self.respond = respond or _not_found
        #: Every request, in arrival order.
        self.requests: list[StubRequest] = []
        #: Replies to give first, one per request, before ``respond`` is asked.
        self.replies: list[StubReply] = []
        self._stop = threading.Event()
        self._lock = threading.Lock()
        owner = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def _handle(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                raw = self.rfile.read(length) if length else b""
                request = StubRequest(
                    self.command,
                    self.path,
                    self.headers,  # case-insensitive, as HTTP headers are
                    json.loads(raw) if raw.strip() else None,
                )
                with owner._lock:
                    owner.requests.append(request)
                    queued = owner.replies.pop(0) if owner.replies else None
                reply = queued if queued is not None else owner.respond(request)
                if reply.delay and owner._stop.wait(reply.delay):
                    return
                data = json.dumps(reply.body).encode()
                self.send_response(reply.status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                for name, value in reply.headers.items():
                    self.send_header(name, value)
                self.end_headers()
                self.wfile.write(data)

            do_GET = do_POST = do_PUT = do_DELETE = _handle  # noqa: N815 - http.server's names

            def log_message(self, format: str, *args: Any) -> None:
                pass

        self._server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self._thread = threading.Thread(
            target=self._server.serve_forever, args=(0.05,), name="stub-server", daemon=True
        )
        self._thread.start()
        self._closed = False

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.server_port)

    @property
    def host(self) -> str:
        """``127.0.0.1:<port>``."""
        return f"127.0.0.1:{self.port}"

    def url(self, path: str = "") -> str:
        """``http://127.0.0.1:<port>`` followed by ``path``."""
        return f"http://{self.host}{path}"

    def close(self) -> None:
        """Stop serving (cutting delayed replies short) and release the port; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._server.shutdown()
        self._server.server_close()
        self._thread.join()
