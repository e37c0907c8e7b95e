"""The console against a hostile world (issue 24 item 5): slow and greedy clients, copied
cookies, and a response nobody audited."""

from __future__ import annotations

import json
import logging
import socket
import urllib.request
from pathlib import Path

import pytest
from starlette.testclient import TestClient

from speechbandit.console import (
    SESSION_COOKIE,
    ServerLimits,
    SessionSigner,
    SessionTable,
    serve_in_thread,
)

from .console_helpers import BASE, make_setup


def _audit(path: Path) -> list[dict[str, object]]:
    audit = path.with_name(path.name + ".console-audit.jsonl")
    return [json.loads(line) for line in audit.read_text().splitlines()]


class _Lines(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


def test_half_open_connections_lock_nobody_out_and_keep_the_log_small(tmp_path: Path) -> None:
    """200 connections from one address, each stuck in its headers: beyond the per-client cap
    they are closed at once, the rest when the header timeout passes; another client is
    served meanwhile, and the log holds a few lines, not one per connection."""
    setup = make_setup(tmp_path)
    lines = _Lines()
    watched = [logging.getLogger(n) for n in ("uvicorn.error", "speechbandit.console")]
    for logger in watched:
        logger.addHandler(lines)
    limits = ServerLimits(header_timeout=1.0, per_client=20, connections=100, log_burst=5)
    server = serve_in_thread(setup.app, "127.0.0.1", 0, limits=limits)
    port = int(server.url.rsplit(":", 1)[1])
    held: list[socket.socket] = []
    try:
        for _ in range(200):
            attacker = socket.socket()
            attacker.bind(("127.0.0.2", 0))  # another loopback address: another client
            attacker.connect(("127.0.0.1", port))
            attacker.sendall(b"GET /login HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
            held.append(attacker)
        with urllib.request.urlopen(f"{server.url}/login", timeout=30) as page:
            assert page.status == 200  # the other client is served
        closed = 0
        for attacker in held:  # every stuck connection is closed by the server
            attacker.settimeout(30)
            try:
                closed += attacker.recv(1024) == b""
            except ConnectionResetError:
                closed += 1
        assert closed == 200
    finally:
        for attacker in held:
            attacker.close()
        server.stop()
        for logger in watched:
            logger.removeHandler(lines)
        setup.learner.close()
    assert len(lines.lines) < 30, lines.lines
    assert any("log lines dropped" in line for line in lines.lines)
    assert not [f for log in watched for f in log.filters if type(f).__name__ == "_LogBudget"]


def test_a_slow_body_is_cut_and_audited(tmp_path: Path) -> None:
    """Headers in, the body never finished: closed after the body timeout, audited."""
    setup = make_setup(tmp_path)
    server = serve_in_thread(setup.app, "127.0.0.1", 0, limits=ServerLimits(body_timeout=0.5))
    port = int(server.url.rsplit(":", 1)[1])
    try:
        slow = socket.create_connection(("127.0.0.1", port))
        slow.sendall(
            b"POST /login HTTP/1.1\r\nHost: 127.0.0.1:%d\r\nOrigin: http://127.0.0.1:%d\r\n"
            b"Content-Type: application/x-www-form-urlencoded\r\nContent-Length: 100\r\n\r\nto"
            % (port, port)
        )
        slow.settimeout(30)
        answer = b""
        while chunk := slow.recv(4096):
            answer += chunk
        slow.close()
    finally:
        server.stop()
        setup.learner.close()
    assert answer == b"" or b"400" in answer.split(b"\r\n", 1)[0]
    assert any(e["path"] == "/login" and e["status"] == 400 for e in _audit(setup.path))


def test_log_out_ends_the_session_for_a_copied_cookie_too(tmp_path: Path) -> None:
    setup = make_setup(tmp_path)
    operator = setup.client("operator")
    thief = TestClient(setup.app, base_url=BASE)
    thief.cookies = operator.cookies  # the cookie, copied
    assert thief.get("/api/status").status_code == 200
    page = operator.get("/status").text
    csrf = page.split('name="csrf" content="')[1].split('"')[0]
    assert operator.post("/logout", data={"csrf": csrf}).url.path == "/login"
    assert thief.get("/api/status").status_code == 401
    # The live sessions are kept on disk (a restart keeps them), the revoked one is gone.
    again = setup.client("operator")
    table = SessionTable(setup.registry.path.with_name(setup.registry.path.name + ".sessions.json"))
    for client, live in ((again, True), (thief, False)):
        nonce = SessionSigner.session_id(client.cookies[SESSION_COOKIE])
        assert table.live(nonce, "op") is live
    assert again.get("/api/status").status_code == 200
    setup.learner.close()


def test_every_response_is_audited_redirects_and_errors_with_their_device(
    tmp_path: Path,
) -> None:
    """The router's 307 (a trailing slash) and a 500 (the learner closed under the console)
    are in the audit file, the 500 with the device that caused it."""
    setup = make_setup(tmp_path)
    operator = setup.client("operator")
    broken = TestClient(setup.app, base_url=BASE, raise_server_exceptions=False)
    broken.cookies = operator.cookies
    redirect = broken.get("/status/", follow_redirects=False)
    assert redirect.status_code == 307 and redirect.headers["x-frame-options"] == "DENY"
    setup.learner.close()
    assert broken.get("/api/status").status_code == 500
    records = _audit(setup.path)
    (moved,) = [r for r in records if r["status"] == 307]
    assert moved["path"] == "/status/" and moved["who"] == "op"
    assert str(moved["reason"]).startswith("redirect to")
    (failed,) = [r for r in records if r["status"] == 500]
    assert failed["who"] == "op" and failed["role"] == "operator"


def test_server_limits_are_checked() -> None:
    from speechbandit.errors import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match="per_client"):
        ServerLimits(per_client=0)
    with pytest.raises(InvalidArgumentError, match="header_timeout"):
        ServerLimits(header_timeout=-1)


def test_the_global_connection_cap_closes_the_one_too_many_at_once(tmp_path: Path) -> None:
    """With every slot held (by several addresses), one more connection is closed at once,
    before its header timeout; a freed slot serves again."""
    setup = make_setup(tmp_path)
    limits = ServerLimits(header_timeout=60.0, per_client=100, connections=6)
    server = serve_in_thread(setup.app, "127.0.0.1", 0, limits=limits)
    port = int(server.url.rsplit(":", 1)[1])
    held: list[socket.socket] = []
    try:
        for index in range(6):
            client = socket.socket()
            client.bind((f"127.0.0.{3 + index % 3}", 0))
            client.connect(("127.0.0.1", port))
            client.sendall(b"GET /login HTTP/1.1\r\nHost: x\r\n")  # headers never end
            held.append(client)
        one_more = socket.create_connection(("127.0.0.1", port))
        one_more.settimeout(30)
        try:
            assert one_more.recv(1024) == b""  # closed although its header timeout is 60 s
        except ConnectionResetError:
            pass
        one_more.close()
        held.pop().close()
        answered = b""
        for _ in range(50):  # the freed slot serves again (once the server saw it close)
            again = socket.create_connection(("127.0.0.1", port))
            again.settimeout(30)
            again.sendall(b"GET /login HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
            try:
                answered = again.recv(64)
            except ConnectionResetError:
                answered = b""
            again.close()
            if answered:
                break
        assert answered.startswith(b"HTTP/1.1 200")
    finally:
        for client in held:
            client.close()
        server.stop()
        setup.learner.close()
