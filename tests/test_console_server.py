"""The reward console served by uvicorn on loopback, over real HTTP: what a kiosk meets.

A body cut short, forwarded headers, failed logins per device, the tablet's missing log-out,
the observers' question, the operator's context for the next visitor, and a favicon.
"""

from __future__ import annotations

import http.client
import json
import logging
import socket
import threading
import time
import urllib.parse
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import attrs
import pytest

from speechbandit.console import (
    SESSION_COOKIE,
    Console,
    Limits,
    OperatorContext,
    ServerHandle,
    create_app,
    serve_in_thread,
)
from speechbandit.errors import InvalidArgumentError
from speechbandit.rewards import MajorityVote

from .console_helpers import Setup, make_setup


@attrs.define
class Reply:
    status: int
    headers: dict[str, str]
    body: str

    def json(self) -> Any:
        return json.loads(self.body)


@attrs.define
class Client:
    """A tiny HTTP client on http.client: one cookie, forms, any header."""

    handle: ServerHandle
    cookie: str | None = None

    def request(
        self, method: str, path: str, fields: dict[str, str] | None = None, **headers: str
    ) -> Reply:
        host, port = urllib.parse.urlsplit(self.handle.url).netloc.rsplit(":", 1)
        connection = http.client.HTTPConnection(host, int(port), timeout=10)
        sent = {k.replace("_", "-"): v for k, v in headers.items()}
        body = None
        if fields is not None:
            body = urllib.parse.urlencode(fields)
            sent["Content-Type"] = "application/x-www-form-urlencoded"
        if self.cookie is not None:
            sent["Cookie"] = f"{SESSION_COOKIE}={self.cookie}"
        try:
            connection.request(method, path, body=body, headers=sent)
            response = connection.getresponse()
            text = response.read().decode("utf-8", "replace")
            reply = Reply(response.status, {k.lower(): v for k, v in response.getheaders()}, text)
        finally:
            connection.close()
        cookie = reply.headers.get("set-cookie", "")
        if cookie.startswith(f"{SESSION_COOKIE}="):
            value = cookie.split(";", 1)[0].split("=", 1)[1].strip('"')
            self.cookie = value or None
        return reply

    def login(self, token: str, device: str | None = None, **headers: str) -> Reply:
        fields = {"token": token} if device is None else {"token": token, "device": device}
        return self.request("POST", "/login", fields, **headers)

    def csrf(self, page: str) -> str:
        text = self.request("GET", page).body
        return text.split('name="csrf" content="', 1)[1].split('"', 1)[0]


@attrs.define
class Served:
    setup: Setup
    handle: ServerHandle

    def client(self, name: str | None = None) -> Client:
        client = Client(self.handle)
        if name is not None:
            assert client.login(self.setup.tokens[name]).status == 303
        return client

    def audit(self) -> list[dict[str, Any]]:
        path = self.setup.path.with_name(self.setup.path.name + ".console-audit.jsonl")
        if not path.exists():
            return []
        return [json.loads(line) for line in path.read_text("utf-8").splitlines()]

    def wait_for_audit(self, count: int) -> list[dict[str, Any]]:
        deadline = time.monotonic() + 60  # generous: a loaded machine is slow, a pass is not
        while len(self.audit()) < count and time.monotonic() < deadline:
            time.sleep(0.02)
        return self.audit()


def _serve(
    folder: Path, *, limits: Limits | None = None, trusted_proxies: str | None = None
) -> Iterator[Served]:
    made = make_setup(folder, limits=limits)
    handle = serve_in_thread(made.app, "127.0.0.1", 0, trusted_proxies=trusted_proxies)
    try:
        yield Served(made, handle)
    finally:
        handle.stop()
        made.learner.close()


@pytest.fixture()
def served(tmp_path: Path) -> Iterator[Served]:
    """A console on a free loopback port, limits out of the way."""
    yield from _serve(tmp_path)


# -- issue 12 item 10: a body cut short ---------------------------------------------------


def _cut_short(served: Served, path: str, cookie: str | None = None) -> None:
    host, port = urllib.parse.urlsplit(served.handle.url).netloc.rsplit(":", 1)
    head = (
        f"POST {path} HTTP/1.1\r\nHost: {host}:{port}\r\n"
        "Content-Type: application/x-www-form-urlencoded\r\nContent-Length: 300\r\n"
        + (f"Cookie: {SESSION_COOKIE}={cookie}\r\n" if cookie else "")
        + "\r\n"
    )
    with socket.create_connection((host, int(port)), timeout=10) as raw:
        raw.sendall(head.encode() + b"token=abc&decision=01")  # 21 of the 300 bytes promised
        time.sleep(0.1)
        raw.shutdown(socket.SHUT_RDWR)


@pytest.mark.parametrize("path", ["/login", "/api/rate"])
def test_a_body_cut_short_is_a_client_error_not_a_500(
    served: Served, path: str, caplog: pytest.LogCaptureFixture
) -> None:
    """The client disconnects mid-body: audited as a 400 refusal, no traceback, server fine."""
    served.setup.decide()
    tablet = served.client("tablet")
    before = len(served.audit())
    with caplog.at_level(logging.INFO):
        _cut_short(served, path, tablet.cookie if path != "/login" else None)
        entries = served.wait_for_audit(before + 1)[before:]
    assert [(e["path"], e["status"], e["outcome"]) for e in entries] == [(path, 400, "refused")]
    assert "cut short" in entries[0]["reason"]
    assert not [r for r in caplog.records if r.levelno >= logging.ERROR], caplog.text
    assert "Traceback" not in caplog.text
    assert tablet.request("GET", "/api/encounter").status == 200  # still serving


# -- issue 12 item 13: forwarded headers and failed logins ----------------------------------


def test_forwarded_for_is_not_believed_by_default(tmp_path: Path) -> None:
    """A fresh X-Forwarded-For per request from loopback does not escape the login limit."""
    for served in _serve(tmp_path, limits=Limits(login=(3, 1e-6))):
        anonymous = served.client()
        codes = [
            anonymous.login("x" * 43, X_Forwarded_For=f"203.0.113.{n}").status for n in range(6)
        ]
        assert codes == [401, 401, 401, 429, 429, 429]
        ips = {e["ip"] for e in served.audit() if e["path"] == "/login"}
        assert ips == {"127.0.0.1"}


def test_forwarded_for_is_believed_from_a_configured_proxy(tmp_path: Path) -> None:
    """Behind a trusted proxy each client is its own address (audit and limits)."""
    for served in _serve(tmp_path, limits=Limits(login=(2, 1e-6)), trusted_proxies="127.0.0.1"):
        anonymous = served.client()
        codes = [
            anonymous.login("x" * 43, X_Forwarded_For=f"203.0.113.{n}").status for n in range(4)
        ]
        assert codes == [401, 401, 401, 401]  # four clients, one failure each
        again = [anonymous.login("x" * 43, X_Forwarded_For="203.0.113.9").status for _ in range(3)]
        assert again == [401, 401, 429]
        ips = {e["ip"] for e in served.audit() if e["path"] == "/login"}
        assert ips == {f"203.0.113.{n}" for n in (0, 1, 2, 3, 9)}
    with pytest.raises(InvalidArgumentError, match="trusted proxy"):
        serve_in_thread(object(), trusted_proxies="not-an-address")


def test_failed_logins_are_limited_per_device_name(tmp_path: Path) -> None:
    """Bad tokens tried for one device lock out that name only; other devices still log in."""
    for served in _serve(tmp_path, limits=Limits(login=(3, 1e-6))):
        attacker = served.client()
        tokens = served.setup.tokens
        codes = [attacker.login("y" * 43, device="tablet").status for _ in range(4)]
        assert codes == [401, 401, 401, 429]
        # The tablet's own name is now locked, even with the right token (until refilled)...
        assert served.client().login(tokens["tablet"], device="tablet").status == 429
        # ...but every other device logs in from the same address, naming itself.
        assert served.client().login(tokens["obs-a"], device="obs-a").status == 303
        assert served.client().login(tokens["operator"], device="op").status == 303
        # A token for another device than the one named is a failure too.
        assert served.client().login(tokens["obs-a"], device="obs-b").status == 401
        # The failures counted against the address as well: nameless logins are limited.
        assert served.client().login("z" * 43).status == 429
        audit = [e for e in served.audit() if e["path"] == "/login" and e["status"] == 401]
        assert {e.get("device") for e in audit} == {"tablet", "obs-b"}


def test_a_name_that_is_no_device_counts_against_the_address(tmp_path: Path) -> None:
    """Inventing a device name per attempt does not give a fresh bucket per attempt."""
    for served in _serve(tmp_path, limits=Limits(login=(3, 1e-6))):
        client = served.client()
        codes = [client.login("y" * 43, device=f"made-up-{n}").status for n in range(5)]
        assert codes == [401, 401, 401, 429, 429]


# -- issue 12 item 14: no log-out on the tablet ---------------------------------------------


def test_the_tablet_has_no_log_out(served: Served) -> None:
    """The kiosk page has no log-out button, and /logout refuses a tablet; observers have one."""
    tablet = served.client("tablet")
    page = tablet.request("GET", "/tablet").body
    assert "/logout" not in page and "log out" not in page.lower()
    csrf = tablet.csrf("/tablet")
    refused = tablet.request("POST", "/logout", {"csrf": csrf})
    assert refused.status == 403 and "set-cookie" not in refused.headers
    assert tablet.request("GET", "/api/encounter").status == 200  # still logged in
    observer = served.client("obs-a")
    assert "/logout" in observer.request("GET", "/observe").body
    out = observer.request("POST", "/logout", {"csrf": observer.csrf("/observe")})
    assert out.status == 303 and observer.cookie is None
    assert "/logout" in served.client("operator").request("GET", "/status").body


# -- issue 19 item 6: a favicon is no warning -------------------------------------------------


def test_a_missing_favicon_is_not_a_warning(
    served: Served, caplog: pytest.LogCaptureFixture
) -> None:
    """Browsers ask for /favicon.ico: a 404 in the audit, logged at INFO, not WARNING."""
    with caplog.at_level(logging.INFO, logger="speechbandit.console"):
        assert served.client().request("GET", "/favicon.ico").status == 404
        assert served.client().request("GET", "/static/missing.css").status == 404
        assert served.client().request("GET", "/api/encounter").status == 401  # still a warning
    by_path = {r.getMessage().split(" ")[2]: r.levelno for r in caplog.records}
    assert by_path["/favicon.ico"] == logging.INFO
    assert by_path["/static/missing.css"] == logging.INFO
    assert by_path["/api/encounter"] == logging.WARNING
    assert [e["status"] for e in served.audit() if e["path"] == "/favicon.ico"] == [404]


# -- issue 15 item 1: what the observers vote on --------------------------------------------


def test_the_observer_page_says_what_it_votes_on(served: Served) -> None:
    """R_c by default: the question names closure, before and during an encounter."""
    observer = served.client("obs-a")
    idle = observer.request("GET", "/api/encounter").json()
    assert idle["encounter"] is None and idle["signal"] == "R_c"
    assert idle["question"]["reward"] == "closure (R_c)"
    served.setup.decide()
    state = observer.request("GET", "/api/encounter").json()
    assert state["open"] and state["needed"] and state["why"] is None
    assert "farewell or thanks" in state["question"]["en"]


def test_the_observer_page_says_when_no_vote_is_needed(served: Served) -> None:
    """R_c already computed from the transcript: no vote, and the page says why."""
    did = served.setup.decide()
    with served.setup.console.lock:
        served.setup.learner.reward(did, 1.0, signal="R_c", source="transcript")
    state = served.client("obs-a").request("GET", "/api/encounter").json()
    assert state["open"] is False and state["needed"] is False
    assert state["why"] == (
        "R_c of this encounter is stored already (source: transcript): no vote is needed"
    )
    observer = served.client("obs-b")
    reply = observer.request(
        "POST", "/api/vote", {"decision": did, "vote": "success", "csrf": observer.csrf("/observe")}
    )
    assert reply.status == 409 and reply.json()["error"] == state["why"]
    assert served.setup.rewards()[did] == {"R_c": 1.0}


def test_observers_voting_on_turns_are_asked_about_turns(tmp_path: Path) -> None:
    """With the R_t condition (votes on R_t) the page asks about turns."""
    made = make_setup(tmp_path)
    try:
        console = Console(made.learner, votes=MajorityVote(3, signal="R_t"))
        app = create_app(console, made.registry)
        with serve_in_thread(app) as handle:
            observer = Served(made, handle).client("obs-a")
            state = observer.request("GET", "/api/encounter").json()
            assert state["signal"] == "R_t" and state["question"]["reward"] == "turns (R_t)"
            assert "two or more turns" in state["question"]["en"]
    finally:
        made.learner.close()


# -- issue 13 item 7: the operator sets the next visitor's context ------------------------------


def test_the_operator_sets_the_next_visitor_s_context(served: Served) -> None:
    """POST /api/context from the operator reaches the ContextSource the robot reads."""
    source = served.setup.app.state.context
    assert isinstance(source, OperatorContext) and source.context() == {}
    operator = served.client("operator")
    csrf = operator.csrf("/status")
    assert operator.request("GET", "/api/context").json() == {
        "context": {},
        "variables": {"crowd": ["no", "yes"], "group": ["group", "single"]},
    }
    reply = operator.request(
        "POST", "/api/context", {"crowd": "yes", "group": "single", "csrf": csrf}
    )
    assert reply.status == 200 and reply.json()["context"] == {"crowd": "yes", "group": "single"}
    assert source.context(None) == {"crowd": "yes", "group": "single"}
    assert source.context("where is the station?") == {"crowd": "yes", "group": "single"}
    # A bad level or an unknown variable changes nothing.
    for bad in ({"crowd": "maybe"}, {"noise": "loud"}, {}):
        assert operator.request("POST", "/api/context", {**bad, "csrf": csrf}).status == 400
    assert source.context() == {"crowd": "yes", "group": "single"}
    # '' clears a variable: unknown again.
    reply = operator.request("POST", "/api/context", {"crowd": "", "csrf": csrf})
    assert reply.json()["context"] == {"group": "single"} and source.context() == {
        "group": "single"
    }
    # Only the operator, with its CSRF token.
    assert operator.request("POST", "/api/context", {"crowd": "no"}).status == 403
    tablet = served.client("tablet")
    tablet_csrf = tablet.csrf("/tablet")
    assert (
        tablet.request("POST", "/api/context", {"crowd": "no", "csrf": tablet_csrf}).status == 403
    )
    assert served.client().request("GET", "/api/context").status == 401
    assert source.context() == {"group": "single"}
    reasons = [e["reason"] for e in served.audit() if e["path"] == "/api/context"]
    assert "context set: crowd=yes, group=single" in reasons


def test_operator_context_is_thread_safe_and_checks_first() -> None:
    """Concurrent sets and reads: every answer is a whole, valid state; refusals change nothing."""
    source = OperatorContext()
    states = [
        {"crowd": "yes", "group": "single"},
        {"crowd": "no", "group": "group"},
    ]
    seen: list[dict[str, object]] = []
    stop = threading.Event()

    def write(state: dict[str, str]) -> None:
        while not stop.is_set():
            source.set(**state)

    def read() -> None:
        while not stop.is_set():
            seen.append(dict(source.context()))

    threads = [threading.Thread(target=write, args=(s,)) for s in states]
    threads.append(threading.Thread(target=read))
    for thread in threads:
        thread.start()
    time.sleep(0.3)
    stop.set()
    for thread in threads:
        thread.join()
    assert seen and all(state in states or state == {} for state in seen)
    assert any(state in states for state in seen)
    before = source.context()
    with pytest.raises(InvalidArgumentError, match="'crowd' must be one of"):
        source.set(group="single", crowd="many")  # the valid group is not stored either
    assert source.context() == before
    with pytest.raises(InvalidArgumentError):
        OperatorContext({"crowd": ("yes",)})
    assert isinstance(source, _ContextSource)


@runtime_checkable
class _ContextSource(Protocol):
    """The robot's ContextSource protocol, as fixed between the helpers (speechbandit.context)."""

    def context(self, utterance: str | None = None) -> Mapping[str, object]: ...
