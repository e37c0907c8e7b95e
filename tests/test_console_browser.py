"""The reward console in a real browser: Debian's headless Chromium driven by Selenium.

Skipped when /usr/bin/chromium or /usr/bin/chromedriver is missing (scripts/setup installs
them). Set SPEECHBANDIT_SCREENSHOTS=DIR to keep a screenshot of each page there.
"""

from __future__ import annotations

import http.server
import json
import os
import shutil
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from speechbandit.console import ServerHandle, serve_in_thread

from .console_helpers import Setup, make_setup

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
pytestmark = pytest.mark.skipif(
    not (CHROMIUM.exists() and CHROMEDRIVER.exists()), reason="needs chromium and chromedriver"
)
WAIT = 10.0


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """One headless Chromium for the module (a fresh profile; cookies cleared per test)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--window-size=1280,900",
        f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}",
    ):
        options.add_argument(flag)
    driver = webdriver.Chrome(options=options, service=Service(str(CHROMEDRIVER)))
    try:
        yield driver
    finally:
        driver.quit()


@pytest.fixture()
def served(tmp_path: Path, browser: object) -> Iterator[tuple[Setup, ServerHandle]]:
    """A console over a fresh store, served by uvicorn on a free loopback port."""
    made = make_setup(tmp_path)
    handle = serve_in_thread(made.app, "127.0.0.1", 0)
    try:
        yield made, handle
    finally:
        handle.stop()
        made.learner.close()
        browser.delete_all_cookies()  # type: ignore[attr-defined]


def _login(driver: object, handle: ServerHandle, setup: Setup, name: str) -> None:
    from selenium.webdriver.support.ui import WebDriverWait

    driver.delete_all_cookies()  # type: ignore[attr-defined]
    driver.get("about:blank")  # type: ignore[attr-defined]  # from /login, #token= would not load
    driver.get(f"{handle.url}/login#token={setup.tokens[name]}")  # type: ignore[attr-defined]
    WebDriverWait(driver, WAIT).until(lambda d: "/login" not in d.current_url)


def _visible(driver: object, element_id: str) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, WAIT).until(lambda d: d.find_element(By.ID, element_id).is_displayed())


def _screenshot(driver: object, tmp_path: Path, name: str) -> None:
    path = tmp_path / f"{name}.png"
    assert driver.save_screenshot(str(path))  # type: ignore[attr-defined]
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    keep = os.environ.get("SPEECHBANDIT_SCREENSHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(keep) / path.name)


def test_tablet_tap_reaches_the_ledger(
    served: tuple[Setup, ServerHandle], browser: object, tmp_path: Path
) -> None:
    """The visitor taps 6: the ledger holds rating 6 and R_u 1, the tablet thanks and resets."""
    from selenium.webdriver.common.by import By

    setup, handle = served
    _login(browser, handle, setup, "tablet")
    assert browser.current_url.endswith("/tablet")  # type: ignore[attr-defined]
    _visible(browser, "wait")
    did = setup.decide()
    _visible(browser, "ask")
    _screenshot(browser, tmp_path, "tablet")
    browser.set_window_size(412, 915)  # type: ignore[attr-defined]  # a phone
    _screenshot(browser, tmp_path, "tablet-phone")
    browser.set_window_size(1280, 900)  # type: ignore[attr-defined]
    browser.find_element(By.CSS_SELECTOR, 'button[data-rating="6"]').click()  # type: ignore[attr-defined]
    _visible(browser, "thanks")
    _screenshot(browser, tmp_path, "tablet-thanks")
    assert setup.rewards()[did] == {"rating": 6.0, "R_u": 1.0}
    next_did = setup.decide()
    _visible(browser, "ask")  # reset for the next visitor, after the thank-you
    assert next_did != did and setup.rewards()[next_did] == {}


def test_three_observers_update_the_learner_once(
    served: tuple[Setup, ServerHandle], browser: object, tmp_path: Path
) -> None:
    """Success, Success, Failure from three observers: one R_c=1 reaches the learner."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    setup, handle = served
    did = setup.decide()
    arm = setup.learner.decision(did).arm
    for count, (name, vote) in enumerate(
        (("obs-a", "success"), ("obs-b", "success"), ("obs-c", "failure")), start=1
    ):
        _login(browser, handle, setup, name)
        _visible(browser, "vote")
        if count == 2:
            _screenshot(browser, tmp_path, "observer")
        assert arm.name not in browser.page_source  # type: ignore[attr-defined]
        browser.find_element(By.CSS_SELECTOR, f'button[data-vote="{vote}"]').click()  # type: ignore[attr-defined]
        WebDriverWait(browser, WAIT).until(
            lambda d, c=count: f"{c} of 3" in d.find_element(By.ID, "count").text
        )
    assert setup.rewards()[did] == {"R_c": 1.0}
    assert setup.learner.posterior(arm).alpha == 2.0 and setup.learner.posterior(arm).beta == 1.0
    events = [json.loads(line) for line in setup.path.read_text().splitlines()]
    assert sum(e["type"] == "reward" for e in events) == 1
    _login(browser, handle, setup, "operator")
    WebDriverWait(browser, WAIT).until(
        lambda d: len(d.find_elements(By.CSS_SELECTOR, "#recent tr")) == 1
    )
    _screenshot(browser, tmp_path, "status")


class _EvilPage(http.server.BaseHTTPRequestHandler):
    """Serves a page that posts a rating to the console from another origin."""

    target = ""

    def do_GET(self) -> None:  # noqa: N802 - the http.server API
        page = (
            f'<form id="f" method="post" action="{self.target}/api/rate">'
            f'<input name="decision" value="{self.path.strip("/")}">'
            '<input name="rating" value="1"><input name="csrf" value="guess"></form>'
            '<script>document.getElementById("f").submit()</script>'
        ).encode()
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(page)))
        self.end_headers()
        self.wfile.write(page)

    def log_message(self, *args: object) -> None:
        """Quiet."""


def test_unauthenticated_and_cross_site_requests_are_refused(
    served: tuple[Setup, ServerHandle], browser: object, tmp_path: Path
) -> None:
    """No session: 401 page and 401 API; a form posted from another origin: 403; no reward.

    127.0.0.1 on another port is the same site, so the SameSite cookie is sent along: the
    origin check refuses it (and the guessed CSRF token would be refused next).
    """
    setup, handle = served
    did = setup.decide()
    browser.delete_all_cookies()  # type: ignore[attr-defined]
    browser.get(f"{handle.url}/tablet")  # type: ignore[attr-defined]
    assert "401" in browser.page_source  # type: ignore[attr-defined]
    browser.get(f"{handle.url}/login")  # type: ignore[attr-defined]
    _screenshot(browser, tmp_path, "login")
    status = browser.execute_async_script(  # type: ignore[attr-defined]
        "const done = arguments[arguments.length - 1];"
        "fetch('/api/rate', {method: 'POST', headers: {'Content-Type':"
        " 'application/x-www-form-urlencoded'}, body: 'decision=' + arguments[0] +"
        " '&rating=7&csrf=x'}).then(r => done(r.status));",
        did,
    )
    assert status == 401
    _login(browser, handle, setup, "tablet")
    handler = type("Evil", (_EvilPage,), {"target": handle.url})
    evil = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=evil.serve_forever, daemon=True)
    thread.start()
    try:
        browser.get(f"http://127.0.0.1:{evil.server_address[1]}/{did}")  # type: ignore[attr-defined]
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(browser, WAIT).until(lambda d: "cross-site request" in d.page_source)
    finally:
        evil.shutdown()
        evil.server_close()
        thread.join()
    assert setup.rewards()[did] == {}
    audit = setup.path.with_name("mall.jsonl.console-audit.jsonl").read_text()
    refusals = [json.loads(line) for line in audit.splitlines()]
    assert any(
        e["path"] == "/api/rate" and e["reason"] == "cross-site request" and e["who"] == "tablet"
        for e in refusals
    )


def test_the_operator_sets_the_next_visitor_in_the_browser(
    served: tuple[Setup, ServerHandle], browser: object, tmp_path: Path
) -> None:
    """The status page's buttons set crowd and group for the next visitor; "1 decision"."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    setup, handle = served
    setup.decide()
    source = setup.app.state.context
    browser.delete_all_cookies()  # type: ignore[attr-defined]
    browser.get("about:blank")  # type: ignore[attr-defined]
    # The link add-device prints names the device (failed logins are limited per name).
    link = f"{handle.url}/login#device=op&token={setup.tokens['operator']}"
    browser.get(link)  # type: ignore[attr-defined]
    WebDriverWait(browser, WAIT).until(lambda d: d.current_url.endswith("/status"))
    WebDriverWait(browser, WAIT).until(
        lambda d: d.find_element(By.ID, "summary").text.startswith("1 decision,")
    )
    for variable, level in (("crowd", "yes"), ("group", "single")):
        selector = f'button[data-variable="{variable}"][data-level="{level}"]'
        WebDriverWait(browser, WAIT).until(
            lambda d, s=selector: d.find_elements(By.CSS_SELECTOR, s)
        )
        browser.find_element(By.CSS_SELECTOR, selector).click()  # type: ignore[attr-defined]
        WebDriverWait(browser, WAIT).until(
            lambda d, v=variable, lv=level: f"{v}={lv}" in d.find_element(By.ID, "context-now").text
        )
    assert source.context() == {"crowd": "yes", "group": "single"}
    _screenshot(browser, tmp_path, "status-context")
    browser.find_element(By.CSS_SELECTOR, 'button[data-variable="crowd"][data-level=""]').click()  # type: ignore[attr-defined]
    WebDriverWait(browser, WAIT).until(lambda d: source.context() == {"group": "single"})


def test_the_observer_page_says_what_it_votes_on_in_the_browser(
    served: tuple[Setup, ServerHandle], browser: object, tmp_path: Path
) -> None:
    """The page names the reward (closure, R_c); with R_c from the transcript, no vote."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    setup, handle = served
    _login(browser, handle, setup, "obs-a")
    WebDriverWait(browser, WAIT).until(
        lambda d: "closure (R_c)" in d.find_element(By.ID, "signal").text
    )
    assert "farewell or thanks" in browser.find_element(By.ID, "question-en").text  # type: ignore[attr-defined]
    did = setup.decide()
    _visible(browser, "vote")
    with setup.console.lock:
        setup.learner.reward(did, 0.0, signal="R_c", source="transcript")
    _visible(browser, "no-vote")
    text = browser.find_element(By.ID, "no-vote").text  # type: ignore[attr-defined]
    assert "No vote needed" in text and "transcript" in text
    assert not browser.find_element(By.ID, "vote").is_displayed()  # type: ignore[attr-defined]
    assert browser.find_element(By.ID, "count").text == ""  # type: ignore[attr-defined]
    _screenshot(browser, tmp_path, "observer-no-vote")
