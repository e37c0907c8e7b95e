"""The reward console over HTTP (Starlette's TestClient): what it accepts and what it refuses."""

from __future__ import annotations

import json
import logging
import os
import re
import stat
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from starlette.testclient import TestClient

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.console import (
    SESSION_COOKIE,
    Console,
    DeviceRegistry,
    Limits,
    RateLimiter,
    SessionSigner,
    create_app,
    registry_path,
)
from speechbandit.errors import InvalidArgumentError, InvalidDataError, Refused

from .console_helpers import BASE, OBSERVERS, Setup, csrf_of, make_setup


@pytest.fixture()
def setup(tmp_path: Path) -> Setup:
    """A fresh console."""
    made = make_setup(tmp_path)
    yield made
    made.learner.close()


def _rate(client: TestClient, decision: str, rating: str, csrf: str, **headers: str) -> int:
    response = client.post(
        "/api/rate",
        data={"decision": decision, "rating": rating, "csrf": csrf},
        headers=headers,
    )
    return response.status_code


def _vote(client: TestClient, decision: str, vote: str) -> int:
    csrf = csrf_of(client, "/observe")
    response = client.post("/api/vote", data={"decision": decision, "vote": vote, "csrf": csrf})
    return response.status_code


def test_tablet_rating_reaches_the_ledger(setup: Setup) -> None:
    """A logged-in tablet rates the current encounter: raw rating and R_u are stored at once."""
    did = setup.decide()
    tablet = setup.client("tablet")
    began = setup.learner.decision(did).timestamp.isoformat(timespec="seconds")
    assert tablet.get("/api/encounter").json() == {"encounter": did, "time": began, "open": True}
    assert _rate(tablet, did, "6", csrf_of(tablet, "/tablet")) == 200
    assert setup.rewards()[did] == {"rating": 6.0, "R_u": 1.0}
    assert tablet.get("/api/encounter").json()["open"] is False


def test_missing_or_wrong_credentials_are_refused(setup: Setup) -> None:
    """No session, a wrong token or a forged cookie: 401, and nothing is stored."""
    did = setup.decide()
    anonymous = setup.client()
    assert anonymous.get("/api/encounter").status_code == 401
    assert anonymous.get("/tablet").status_code == 401
    assert _rate(anonymous, did, "6", "0" * 64) == 401
    wrong = anonymous.post("/login", data={"token": "x" * 43})
    assert wrong.status_code == 401 and "unknown token" in wrong.text and "<form" in wrong.text
    assert anonymous.post("/login", data={"token": ""}).status_code == 401
    forged = setup.client()
    forged.cookies.set(SESSION_COOKIE, "tablet.0123456789abcdef.1." + "0" * 32 + "." + "0" * 64)
    assert forged.get("/api/encounter").status_code == 401
    assert setup.rewards()[did] == {}


def test_csrf_token_and_origin_are_required(setup: Setup) -> None:
    """A POST without the session's CSRF token, or from another origin, is refused with 403."""
    did = setup.decide()
    tablet = setup.client("tablet")
    csrf = csrf_of(tablet, "/tablet")
    assert _rate(tablet, did, "6", "") == 403
    assert _rate(tablet, did, "6", "f" * 64) == 403
    other = setup.client("tablet")
    assert _rate(tablet, did, "6", csrf_of(other, "/tablet")) == 403
    assert _rate(tablet, did, "6", csrf, origin="http://evil.example") == 403
    assert _rate(tablet, did, "6", csrf, **{"sec-fetch-site": "cross-site"}) == 403
    assert setup.rewards()[did] == {}
    assert _rate(tablet, did, "6", csrf, origin=BASE) == 200


def test_roles_are_enforced(setup: Setup) -> None:
    """Each role reaches only its own pages and endpoints (403 otherwise)."""
    did = setup.decide()
    tablet, observer, operator = (setup.client(n) for n in ("tablet", "obs-a", "operator"))
    assert tablet.get("/observe").status_code == 403
    assert tablet.get("/api/status").status_code == 403
    assert observer.get("/tablet").status_code == 403
    assert operator.get("/api/encounter").status_code == 403
    csrf = csrf_of(observer, "/observe")
    response = observer.post("/api/rate", data={"decision": did, "rating": "7", "csrf": csrf})
    assert response.status_code == 403
    csrf = csrf_of(tablet, "/tablet")
    response = tablet.post("/api/vote", data={"decision": did, "vote": "success", "csrf": csrf})
    assert response.status_code == 403
    assert setup.rewards()[did] == {}
    assert operator.get("/status").status_code == 200


def test_only_the_encounter_that_just_ended_can_be_rated_once(setup: Setup) -> None:
    """An older encounter, a second rating and malformed ratings are refused; nothing changes."""
    first = setup.decide()
    second = setup.decide()
    tablet = setup.client("tablet")
    csrf = csrf_of(tablet, "/tablet")
    assert _rate(tablet, first, "7", csrf) == 409
    for bad in ("0", "8", "6.0", "abc", "", "-1", "1e1", " 6"):
        assert _rate(tablet, second, bad, csrf) == 400, bad
    assert _rate(tablet, "0" * 26, "6", csrf) == 409
    assert _rate(tablet, "not-an-id", "6", csrf) == 400
    assert setup.rewards() == {first: {}, second: {}}
    assert _rate(tablet, second, "3", csrf) == 200
    assert _rate(tablet, second, "3", csrf) == 409
    assert _rate(tablet, second, "7", csrf) == 409
    assert setup.rewards()[second] == {"rating": 3.0, "R_u": 0.0}


def test_three_observers_update_the_learner_once(setup: Setup) -> None:
    """2 of 3 decides and is sent once; a repeat voter and a fourth observer are refused."""
    did = setup.decide()
    arm = setup.learner.decision(did).arm
    clients = {name: setup.client(name) for name in OBSERVERS}
    state = clients["obs-a"].get("/api/encounter").json()
    assert state == {
        "encounter": did,
        "time": setup.learner.decision(did).timestamp.isoformat(timespec="seconds"),
        "open": True,
        "votes": 0,
        "voters": 3,
        "voted": False,
        "decided": False,
        "signal": "R_c",
        "question": {
            "reward": "closure (R_c)",
            "en": "Did the visitor close the talk with a farewell or thanks?",
            "ja": "来訪者は別れのあいさつかお礼で会話を終えましたか？",
        },
        "needed": True,
        "why": None,
    }
    # The random decision id may contain the arm's letters ("...SD..."): leave it out.
    assert arm.name not in json.dumps({k: v for k, v in state.items() if k != "encounter"})
    assert _vote(clients["obs-a"], did, "success") == 200
    assert _vote(clients["obs-a"], did, "failure") == 409
    assert setup.rewards()[did] == {}
    assert _vote(clients["obs-b"], did, "success") == 200
    assert setup.rewards()[did] == {"R_c": 1.0}
    assert setup.learner.posterior(arm).alpha == 2.0
    assert _vote(clients["obs-c"], did, "failure") == 200
    assert _vote(clients["obs-d"], did, "failure") == 409
    assert setup.learner.posterior(arm).alpha == 2.0 and setup.learner.posterior(arm).beta == 1.0
    rewards = [
        json.loads(line)
        for line in setup.path.read_text().splitlines()
        if json.loads(line)["type"] == "reward"
    ]
    assert len(rewards) == 1 and rewards[0]["source"] == "observers"
    assert clients["obs-c"].get("/api/encounter").json()["decided"] is True
    audit = setup.path.with_name("mall.jsonl.console-audit.jsonl").read_text().splitlines()
    cast = [json.loads(line) for line in audit if '"path": "/api/vote"' in line]
    accepted = [(e["who"], e["vote"]) for e in cast if e["outcome"] == "accepted"]
    assert accepted == [("obs-a", "success"), ("obs-b", "success"), ("obs-c", "failure")]


def test_votes_only_for_an_open_decision(setup: Setup) -> None:
    """Votes for an old, unknown or malformed decision, or a bad vote value, change nothing."""
    old = setup.decide()
    setup.decide()
    observer = setup.client("obs-a")
    assert _vote(observer, old, "success") == 409
    assert _vote(observer, "Z" * 26, "success") == 409
    assert _vote(observer, "bad", "success") == 400
    for bad in ("", "yes", "Success", "1", "true"):
        assert _vote(observer, old, bad) == 400
    assert all(not rewards for rewards in setup.rewards().values())


def test_expired_decision_takes_no_rating_or_vote(tmp_path: Path) -> None:
    """After the reward timeout the encounter is closed: 409 for the tablet and observers."""
    now = [1000.0]
    made = make_setup(tmp_path, clock=lambda: now[0], reward_timeout=60.0)
    try:
        did = made.decide()
        now[0] += 120.0
        tablet, observer = made.client("tablet"), made.client("obs-a")
        assert _rate(tablet, did, "6", csrf_of(tablet, "/tablet")) == 409
        assert _vote(observer, did, "success") == 409
        assert made.rewards()[did] == {}
    finally:
        made.learner.close()


def test_rate_limits(tmp_path: Path) -> None:
    """Too many posts per device, or logins per IP, get 429 and are not stored."""
    made = make_setup(tmp_path, limits=Limits(post=(2, 1e-6), login=(8, 1e-6)))
    try:
        did = made.decide()
        tablet = made.client("tablet")
        csrf = csrf_of(tablet, "/tablet")
        assert _rate(tablet, did, "x", csrf) == 400
        assert _rate(tablet, did, "x", csrf) == 400
        assert _rate(tablet, did, "6", csrf) == 429
        assert made.rewards()[did] == {}
        anonymous = made.client()
        codes = [anonymous.post("/login", data={"token": "y" * 43}).status_code for _ in range(9)]
        assert codes[-1] == 429 and 401 in codes
    finally:
        made.learner.close()
    made = make_setup(tmp_path / "ip", limits=Limits(request=(3, 1e-6)))
    try:
        client = made.client()
        codes = [client.get("/login").status_code for _ in range(4)]
        assert codes == [200, 200, 200, 429]
    finally:
        made.learner.close()
    limiter = RateLimiter(1, 1.0, clock=lambda: 0.0, max_keys=1)
    assert limiter.allow("a") and not limiter.allow("a") and limiter.allow("b")
    assert limiter.allow("a")  # "a" was evicted: a fresh bucket


def test_removed_or_renewed_device_loses_its_session(setup: Setup) -> None:
    """Removing a device, or giving it a new token, ends its sessions at once."""
    tablet = setup.client("tablet")
    observer = setup.client("obs-a")
    assert tablet.get("/api/encounter").status_code == 200
    setup.registry.remove("tablet")
    assert tablet.get("/api/encounter").status_code == 401
    setup.registry.add("obs-a", "observer", replace=True)
    assert observer.get("/api/encounter").status_code == 401
    assert setup.client().post("/login", data={"token": setup.tokens["obs-a"]}).status_code == 401


def test_a_logged_in_device_can_log_in_again(setup: Setup) -> None:
    """Opening the device's link again while logged in (no CSRF field on the form) works."""
    tablet = setup.client("tablet")
    again = tablet.post("/login", data={"token": setup.tokens["tablet"]})
    assert again.status_code == 200 and again.url.path == "/tablet"
    assert tablet.post("/login", data={"token": setup.tokens["obs-a"]}).url.path == "/observe"


def test_session_cookie_flags(setup: Setup) -> None:
    """The session cookie is HttpOnly and SameSite=Strict, and Secure over https."""
    for base, secure in ((BASE, False), ("https://127.0.0.1", True)):
        client = TestClient(setup.app, base_url=base, follow_redirects=False)
        response = client.post("/login", data={"token": setup.tokens["tablet"]})
        assert response.status_code == 303 and response.headers["location"] == "/tablet"
        cookie = response.headers["set-cookie"].lower()
        assert "httponly" in cookie and "samesite=strict" in cookie
        assert ("secure" in cookie.split("; ")) is secure


def test_malformed_bodies_are_refused(setup: Setup) -> None:
    """JSON bodies, oversized forms and repeated fields get 415/413/400."""
    did = setup.decide()
    tablet = setup.client("tablet")
    csrf = csrf_of(tablet, "/tablet")
    response = tablet.post("/api/rate", json={"decision": did, "rating": 6, "csrf": csrf})
    assert response.status_code == 415
    response = tablet.post("/api/rate", data={"decision": did, "rating": "6", "pad": "x" * 5000})
    assert response.status_code == 413
    body = f"decision={did}&rating=6&rating=7&csrf={csrf}"
    headers = {"content-type": "application/x-www-form-urlencoded"}
    assert tablet.post("/api/rate", content=body, headers=headers).status_code == 400
    assert tablet.post("/api/rate", content=b"\xff\xfe", headers=headers).status_code == 400
    assert tablet.get("/api/rate").status_code == 405
    assert tablet.get("/nowhere").status_code == 404
    assert setup.rewards()[did] == {}


def test_every_request_is_audited(setup: Setup, caplog: pytest.LogCaptureFixture) -> None:
    """Accepted and refused requests go to the audit file and the logger, with who and why."""
    did = setup.decide()
    with caplog.at_level(logging.INFO, logger="speechbandit.console"):
        tablet = setup.client("tablet")
        _rate(tablet, did, "6", "wrong")
        _rate(tablet, did, "6", csrf_of(tablet, "/tablet"))
    entries = [
        json.loads(line)
        for line in setup.path.with_name("mall.jsonl.console-audit.jsonl").read_text().splitlines()
    ]
    refused = [e for e in entries if e["path"] == "/api/rate" and e["outcome"] == "refused"]
    accepted = [e for e in entries if e["path"] == "/api/rate" and e["outcome"] == "accepted"]
    assert refused[0]["who"] == "tablet" and refused[0]["reason"] == "missing or wrong CSRF token"
    assert accepted[0]["reason"] == f"rated {did}: 6" and accepted[0]["ip"] == "testclient"
    assert accepted[0]["decision"] == did and accepted[0]["rating"] == "6"
    assert any("refused POST /api/rate" in r.getMessage() for r in caplog.records)
    assert any(r.levelno == logging.WARNING for r in caplog.records)


def test_status_page_for_the_operator(setup: Setup) -> None:
    """The operator sees every arm's posterior, the pending decisions and recent rewards."""
    did = setup.decide()
    tablet = setup.client("tablet")
    _rate(tablet, did, "7", csrf_of(tablet, "/tablet"))
    pending = setup.decide()
    status = setup.client("operator").get("/api/status").json()
    assert [p["arm"] for p in status["posteriors"]] == [a.name for a in SPEECH_ARMS]
    assert [p["decision"] for p in status["pending"]] == [pending, did][: status["pending_count"]]
    assert {(r["signal"], r["value"]) for r in status["recent"]} == {("rating", 7.0), ("R_u", 1.0)}


def test_device_registry_validates_and_hides_tokens(tmp_path: Path) -> None:
    """Bad names and roles, duplicates and malformed files are refused; only hashes are kept."""
    path = registry_path(tmp_path / "s.db")
    registry = DeviceRegistry(path)
    token = registry.add("t1", "tablet")
    assert token not in path.read_text()
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    for name, role in (("", "tablet"), ("a.b", "tablet"), ("x" * 41, "tablet"), ("ok", "admin")):
        with pytest.raises(InvalidArgumentError):
            registry.add(name, role)
    with pytest.raises(InvalidArgumentError, match="exists"):
        registry.add("t1", "observer")
    with pytest.raises(InvalidArgumentError, match="no device"):
        registry.remove("nobody")
    before = path.read_text()
    for text in (
        "{",
        "[]",
        '{"v": 1, "secret": "00", "devices": {}}',
        json.dumps({"v": 1, "secret": "0" * 64, "devices": {"t1": {"role": "boss"}}}),
    ):
        path.write_text(text)
        with pytest.raises(InvalidDataError):
            DeviceRegistry(path)
    path.write_text(before)
    assert DeviceRegistry(path).authenticate(token) is not None
    with pytest.raises(InvalidDataError):
        DeviceRegistry(tmp_path / "missing.json", create=False)


def test_session_signer_refuses_expired_and_tampered_cookies() -> None:
    """A cookie past its lifetime, or changed in any field, does not verify."""
    now = [1000.0]
    signer = SessionSigner(b"s" * 32, ttl=60.0, clock=lambda: now[0])
    cookie = signer.issue("tab", "0123456789abcdef")
    assert signer.verify(cookie) == ("tab", "0123456789abcdef")
    assert signer.verify(cookie.replace("tab", "tac", 1)) is None
    assert SessionSigner(b"t" * 32, clock=lambda: now[0]).verify(cookie) is None
    now[0] += 61.0
    assert signer.verify(cookie) is None
    with pytest.raises(ValueError):
        SessionSigner(b"short")


def test_sqlite_store_through_an_executor(tmp_path: Path) -> None:
    """A SQLite learner opened in a one-thread executor serves the console from any thread."""
    executor = ThreadPoolExecutor(max_workers=1)
    path = tmp_path / "mall.db"
    policy = ThompsonSampling(SPEECH_ARMS, seed=3)
    learner = executor.submit(Learner.open, path, policy).result()
    try:
        console = Console(learner, executor=executor)
        registry = DeviceRegistry(registry_path(path))
        token = registry.add("tab", "tablet")
        client = TestClient(create_app(console, registry), base_url=BASE)
        client.post("/login", data={"token": token})
        did = console.call(lambda: learner.decide().id)
        response = client.post(
            "/api/rate", data={"decision": did, "rating": "6", "csrf": csrf_of(client, "/tablet")}
        )
        assert response.status_code == 200
        assert console.call(lambda: learner.posterior(learner.decision(did).arm).alpha) == 2.0
    finally:
        executor.submit(learner.close).result()
        executor.shutdown()


def test_console_validates_its_arguments(setup: Setup) -> None:
    """A console needs a writable learner, a callable feed and distinct signals."""
    from speechbandit.rewards import MajorityVote

    with pytest.raises(ValueError, match="Learner"):
        Console("not a learner")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="callable"):
        Console(setup.learner, feed=42)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="differ"):
        Console(setup.learner, votes=MajorityVote(3, signal="R_u"))
    with pytest.raises(ValueError, match="recent"):
        Console(setup.learner, recent=-1)


def test_a_custom_feed_decides_what_may_be_rated(setup: Setup) -> None:
    """The loop's feed is used: None means nothing to rate; its id is the only one open."""
    first = setup.decide()
    setup.decide()
    current: list[str | None] = [None]
    setup.console.feed = lambda: current[0]
    tablet = setup.client("tablet")
    csrf = csrf_of(tablet, "/tablet")
    assert tablet.get("/api/encounter").json() == {"encounter": None, "open": False}
    current[0] = first
    assert _rate(tablet, first, "5", csrf) == 200
    assert setup.rewards()[first] == {"rating": 5.0, "R_u": 0.0}


def test_vote_timeout_closes_a_ballot_by_the_tie_rule(tmp_path: Path) -> None:
    """An observer missing after vote_timeout: the ballot follows its tie rule, sent once."""
    from speechbandit.rewards import MajorityVote

    now = [0.0]
    learner = Learner.open(tmp_path / "t.jsonl", ThompsonSampling(SPEECH_ARMS, seed=2))
    try:
        votes = MajorityVote(3, signal="R_t", tie="failure")
        console = Console(learner, votes=votes, vote_timeout=30.0, clock=lambda: now[0])
        first = learner.decide()
        console.vote("A", first.id, True)
        console.vote("B", first.id, False)
        now[0] = 29.0
        assert console.encounter("observer", "C")["decided"] is False
        now[0] = 31.0
        state = console.encounter("observer", "C")
        assert state["decided"] is True and state["open"] is False
        assert learner.decision(first.id).rewards["R_t"].value == 0.0
        with pytest.raises(Refused, match="over"):
            console.vote("C", first.id, True)
        second = learner.decide()
        console.vote("A", second.id, True)
        now[0] = 100.0
        console.encounter("observer", "B")
        assert learner.decision(second.id).rewards["R_t"].value == 0.0
        silent = Console(
            learner, votes=MajorityVote(3, signal="R_c"), vote_timeout=1.0, clock=lambda: now[0]
        )
        third = learner.decide()
        silent.vote("A", third.id, True)
        now[0] = 200.0
        silent.encounter("observer", "B")
        assert "R_c" not in learner.decision(third.id).rewards  # no_reward: missing data
        with pytest.raises(ValueError, match="vote_timeout"):
            Console(learner, vote_timeout=0)
    finally:
        learner.close()


def test_pages_load_nothing_from_elsewhere(setup: Setup) -> None:
    """Every page links only the app's own files, which exist, under a strict CSP."""
    for name, page in (("tablet", "/tablet"), ("obs-a", "/observe"), ("operator", "/status")):
        client = setup.client(name)
        response = client.get(page)
        assert "script-src 'self'" in response.headers["content-security-policy"]
        assert response.headers["x-frame-options"] == "DENY"
        links = re.findall(r'(?:src|href|action)="([^"]*)"', response.text)
        assert links and all(link.startswith("/") and not link.startswith("//") for link in links)
        for link in links:
            if link.startswith("/static/"):
                served = client.get(link)
                assert served.status_code == 200 and served.text
                kind = "text/css" if link.endswith(".css") else "text/javascript"
                assert served.headers["content-type"].startswith(kind)
        assert "<script>" not in response.text  # no inline script (the CSP forbids it)
