"""A Hypothesis fuzz of the console's form inputs: never a 500, nothing stored when refused."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from .console_helpers import Setup, csrf_of, make_setup
from .strategies import console_forms


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """One console, with logged-in tablet and observer clients and an anonymous one."""
    setup = make_setup(tmp_path_factory.mktemp("fuzz"))
    clients = {"tablet": setup.client("tablet"), "obs-a": setup.client("obs-a")}
    clients["anonymous"] = setup.client()
    csrf = [csrf_of(clients["tablet"], "/tablet"), csrf_of(clients["obs-a"], "/observe")]
    yield {"setup": setup, "clients": clients, "csrf": csrf}
    setup.learner.close()


def _snapshot(setup: Setup) -> tuple[int, dict[str, dict[str, float]]]:
    return setup.path.stat().st_size, setup.rewards()


@settings(max_examples=150, deadline=None)
@given(
    data=st.data(),
    endpoint=st.sampled_from(["/api/rate", "/api/vote", "/login", "/logout"]),
    who=st.sampled_from(["tablet", "obs-a", "anonymous", "matching"]),
    raw=st.sampled_from([None, None, None, b""]) | st.binary(max_size=64),
)
def test_fuzzed_forms_never_fail_and_refusals_store_nothing(
    fuzzed: dict[str, Any], data: st.DataObject, endpoint: str, who: str, raw: bytes | None
) -> None:
    """Any form to any POST endpoint: a 2xx/3xx/4xx answer, and the ledger unchanged unless 200."""
    setup: Setup = fuzzed["setup"]
    if who == "matching":  # the role the endpoint is for
        who = "obs-a" if endpoint == "/api/vote" else "tablet"
    new_encounter = data.draw(st.booleans())
    if new_encounter or not setup.learner.decision_ids():
        setup.decide()
    ids = setup.learner.decision_ids()
    good = {
        "decision": [ids[-1], ids[0]],
        "rating": [str(n) for n in range(1, 8)],
        "vote": ["success", "failure"],
        "csrf": [fuzzed["csrf"][0 if who == "tablet" else 1]],
        "token": [setup.tokens["tablet"], setup.tokens["obs-a"]],
    }
    form = data.draw(console_forms(good))
    client = fuzzed["clients"][who]
    before = _snapshot(setup)
    headers = {"content-type": "application/x-www-form-urlencoded"}
    if raw is not None:
        response = client.post(endpoint, content=raw, headers=headers, follow_redirects=False)
    else:
        response = client.post(endpoint, data=form, follow_redirects=False)
    event(f"{endpoint} {response.status_code}")
    assert response.status_code < 500, response.text
    if endpoint in ("/login", "/logout") and response.status_code == 303:
        if who == "anonymous":  # logged in: start a fresh anonymous client
            fuzzed["clients"][who] = setup.client()
        else:  # logged out, or in again (a new cookie, a new CSRF token): log in afresh
            fuzzed["clients"][who] = setup.client(who)
            page = "/tablet" if who == "tablet" else "/observe"
            fuzzed["csrf"][0 if who == "tablet" else 1] = csrf_of(fuzzed["clients"][who], page)
        assert _snapshot(setup) == before
    elif response.status_code != 200:
        assert _snapshot(setup) == before
    else:
        after = _snapshot(setup)[1]
        changed = {did for did in after if after[did] != before[1].get(did)}
        assert changed <= {form.get("decision")}
        for rewards in after.values():
            assert set(rewards) <= {"rating", "R_u", "R_c"}
            assert rewards.get("rating", 1) in range(1, 8)


@settings(max_examples=100, deadline=None)
@given(
    form=st.dictionaries(
        st.sampled_from(["crowd", "group", "noise", "csrf", ""]) | st.text(max_size=8),
        st.sampled_from(["yes", "no", "group", "single", ""]) | st.text(max_size=8),
        max_size=4,
    ),
    with_csrf=st.booleans(),
)
def test_fuzzed_context_forms_leave_a_valid_context(
    fuzzed: dict[str, Any], form: dict[str, str], with_csrf: bool
) -> None:
    """Any form to POST /api/context: no 5xx; refused, the context is unchanged; always valid."""
    setup: Setup = fuzzed["setup"]
    if "operator" not in fuzzed["clients"]:
        fuzzed["clients"]["operator"] = setup.client("operator")
        fuzzed["operator-csrf"] = csrf_of(fuzzed["clients"]["operator"], "/status")
    source = setup.app.state.context
    before = dict(source.context())
    if with_csrf:
        form = {**form, "csrf": fuzzed["operator-csrf"]}
    response = fuzzed["clients"]["operator"].post("/api/context", data=form)
    event(f"/api/context {response.status_code}")
    assert response.status_code < 500, response.text
    after = dict(source.context())
    if response.status_code != 200:
        assert after == before
    levels = {"crowd": {"no", "yes"}, "group": {"group", "single"}}
    assert all(value in levels[name] for name, value in after.items())
