"""The paper's four conditions, each run end to end: ``speechbandit run --console``, browsers.

Each condition is one ``speechbandit run --config robot.toml --console 127.0.0.1:0``
subprocess fed a visitor on stdin, scored from Debian's headless Chromium (one browser for
the module, logging in as each device in turn):

- R_u: the tablet rates the encounter that just ended; the policy learns R_u from it;
- R_c, R_t: three observers vote, two of three decide, and the policy learns the vote, the
  transcript's judgement (which the votes contradict here) being kept as R_c_transcript or
  R_t_transcript beside it;
- uniform: every decision is made with probability 1/6, and the tablet's rating is still
  recorded (the analysis' baseline).

Skipped when /usr/bin/chromium or /usr/bin/chromedriver is missing, except on CI.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from speechbandit import Learner
from speechbandit.ledger import interactions

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not (CHROMIUM.exists() and CHROMEDRIVER.exists()) and not os.environ.get("CI"),
        reason="needs chromium and chromedriver (scripts/setup installs them; CI must have them)",
    ),
]
WAIT = 30.0  # generous: the machine is shared; every wait polls and returns as soon as it can
OBSERVERS = ("obs-a", "obs-b", "obs-c")

CONFIG = """
[store]
path = "study.db"
learn_from = "{learn_from}"

[policy]
kind = "{kind}"
pulls_per_arm = 0
seed = 7

[speech]
engine = "none"

[rewards]
closure = "{closure}"
turns = "{turns}"
"""


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """One headless Chromium for the module; each device logs in on it in turn."""
    pytest.importorskip("selenium")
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


class Run:
    """``speechbandit run --console`` as a subprocess; its output read by a thread."""

    def __init__(self, config: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config)]
            + ["--console", "127.0.0.1:0"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,  # one pipe, read by one thread: neither can fill up
            text=True,
        )
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()
        try:
            self.url = self.wait_for(r"^= console on (http://\S+)").group(1)
            self.wait_for(r"^= store .*\(created, 0 decisions, learning from ")
        except BaseException:
            self.close()
            raise

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str) -> re.Match[str]:
        """The first output line matching ``pattern``, polled for until WAIT has passed."""
        deadline = time.monotonic() + WAIT
        while True:
            for line in list(self.lines):
                match = re.search(pattern, line)
                if match is not None:
                    return match
            alive = self.process.poll() is None or self.reader.is_alive()
            assert alive and time.monotonic() < deadline, (
                f"no line matching {pattern!r} in the output:\n" + "\n".join(self.lines)
            )
            time.sleep(0.05)

    def visitor(self, *said: str) -> str:
        """A visitor says ``said`` and leaves; the id of the encounter that closed."""
        assert self.process.stdin is not None
        before = len(self.closed())
        self.process.stdin.write("".join(f"{text}\n" for text in said) + "\n")
        self.process.stdin.flush()
        deadline = time.monotonic() + WAIT
        while len(self.closed()) == before:
            assert time.monotonic() < deadline, "\n".join(self.lines)
            time.sleep(0.05)
        return self.closed()[-1]

    def closed(self) -> list[str]:
        return [
            m.group(1)
            for m in map(re.compile(r"^= encounter (\w+) closed").search, list(self.lines))
            if m
        ]

    def finish(self) -> str:
        """End of input: the run serves no more visitors and exits 0; its output."""
        assert self.process.stdin is not None
        self.process.stdin.close()
        status = self.process.wait(timeout=WAIT)
        self.reader.join(WAIT)
        output = "\n".join(self.lines)
        assert status == 0, output
        return output

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.reader.join(WAIT)  # the output ends with the process: then close its pipe
        for pipe in (self.process.stdin, self.process.stdout):
            if pipe is not None:
                pipe.close()


def login(driver: Any, url: str, name: str, token: str) -> None:
    """The device ``name`` logs in with the link add-device prints."""
    from selenium.webdriver.support.ui import WebDriverWait

    driver.delete_all_cookies()
    driver.get("about:blank")  # from /login itself, a new #token= would not load
    driver.get(f"{url}/login#device={name}&token={token}")
    WebDriverWait(driver, WAIT).until(lambda d: "/login" not in d.current_url)


def shown(driver: Any, element_id: str) -> None:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    WebDriverWait(driver, WAIT).until(lambda d: d.find_element(By.ID, element_id).is_displayed())


def tablet_rates(driver: Any, run: Run, token: str, rating: int) -> None:
    """The tablet taps ``rating`` for the encounter that just ended, and says thank you."""
    from selenium.webdriver.common.by import By

    login(driver, run.url, "entrance", token)
    assert driver.current_url.endswith("/tablet")
    shown(driver, "ask")
    driver.find_element(By.CSS_SELECTOR, f'button[data-rating="{rating}"]').click()
    shown(driver, "thanks")


def observers_vote(driver: Any, run: Run, tokens: dict[str, str], votes: list[str]) -> None:
    """Three observers vote in turn; the first two agree, so their vote is the reward."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import WebDriverWait

    for count, (name, vote) in enumerate(zip(OBSERVERS, votes, strict=True), start=1):
        login(driver, run.url, name, tokens[name])
        assert driver.current_url.endswith("/observe")
        shown(driver, "vote")
        driver.find_element(By.CSS_SELECTOR, f'button[data-vote="{vote}"]').click()
        WebDriverWait(driver, WAIT).until(
            lambda d, c=count: f"{c} of 3" in d.find_element(By.ID, "count").text
        )
        if count == 2:  # two of three decide: the majority is certain and stored now
            WebDriverWait(driver, WAIT).until(
                lambda d: "decided" in d.find_element(By.ID, "count").text
            )


def start(tmp_path: Path, **settings: str) -> tuple[Run, dict[str, str]]:
    """A robot.toml for the condition, its devices added, and run --console started."""
    from speechbandit.console import DeviceRegistry, registry_path

    config = tmp_path / "robot.toml"
    config.write_text(CONFIG.format(**settings), "utf-8")
    registry = DeviceRegistry(registry_path(tmp_path / "study.db"), create=True)
    tokens = {"entrance": registry.add("entrance", "tablet")}
    for name in OBSERVERS:
        tokens[name] = registry.add(name, "observer")
    return Run(config), tokens


CONDITIONS = {
    "R_u": {
        "learn_from": "R_u",
        "kind": "thompson",
        "closure": "transcript",
        "turns": "transcript",
    },
    "R_c": {"learn_from": "R_c", "kind": "thompson", "closure": "observers", "turns": "transcript"},
    "R_t": {"learn_from": "R_t", "kind": "thompson", "closure": "transcript", "turns": "observers"},
    "uniform": {
        "learn_from": "R_u",
        "kind": "uniform",
        "closure": "transcript",
        "turns": "transcript",
    },
}


@pytest.mark.parametrize("condition", list(CONDITIONS))
def test_each_study_condition_runs_from_the_command_line_with_browsers(
    condition: str, tmp_path: Path, browser: Any
) -> None:
    """The condition's reward reaches the ledger from the browser and is what the policy learnt."""
    pytest.importorskip("httpx2")  # the console's extra
    run, tokens = start(tmp_path, **CONDITIONS[condition])
    try:
        if condition == "R_u":
            # The transcript says no closure and one turn; the visitor rates 6 (R_u = 1).
            did = run.visitor("Hello")
            tablet_rates(browser, run, tokens["entrance"], 6)
            run.wait_for(rf"^= reward R_u=1 for {did} \(tablet\)")
            learnt, expected = "R_u", 1.0
        elif condition == "R_c":
            # The visitor thanks the robot (R_c_transcript = 1); the observers judge no closure.
            did = run.visitor("Where are the toilets?", "Thank you!")
            run.wait_for(rf"^= reward R_c_transcript=1 for {did} \(transcript\)")
            observers_vote(browser, run, tokens, ["failure", "failure", "success"])
            run.wait_for(rf"^= reward R_c=0 for {did} \(observers\)")
            learnt, expected = "R_c", 0.0
        elif condition == "R_t":
            # One visitor turn (R_t_transcript = 0); the observers judge a real exchange.
            did = run.visitor("Hello")
            run.wait_for(rf"^= reward R_t_transcript=0 for {did} \(transcript\)")
            observers_vote(browser, run, tokens, ["success", "success", "failure"])
            run.wait_for(rf"^= reward R_t=1 for {did} \(observers\)")
            learnt, expected = "R_t", 1.0
        else:
            first = run.visitor("Where are the toilets?", "Thank you!")
            did = run.visitor("Hello")
            assert did != first
            tablet_rates(browser, run, tokens["entrance"], 7)
            run.wait_for(rf"^= reward R_u=1 for {did} \(tablet\)")
            learnt, expected = "R_u", 1.0
        output = run.finish()
    finally:
        browser.delete_all_cookies()
        run.close()
    assert output.count(f"= reward {learnt}=") == 1  # one reward: the third vote decides nothing

    store = tmp_path / "study.db"
    rows = {row["decision_id"]: row for row in interactions(store)}
    row = rows[did]
    assert row[learnt] == expected
    if condition in ("R_c", "R_t"):
        # Beside the vote, the transcript's contrary judgement, for the agreement (kappa).
        assert row[f"{learnt}_transcript"] == 1.0 - expected
        # The other signal still comes from the transcript.
        if learnt == "R_c":
            assert row["R_t"] == 1.0
        else:
            assert row["R_c"] == 0.0
    else:
        assert row["rating"] == (6.0 if condition == "R_u" else 7.0)
        if condition == "R_u":  # the transcript's signals disagree with the rating
            assert (row["R_c"], row["R_t"]) == (0.0, 0.0)
    with Learner.open(store, readonly=True) as ledger:
        decision = ledger.decision(did)
        assert decision.rewards[learnt].value == expected
        assert decision.rewards[learnt].source == ("tablet" if learnt == "R_u" else "observers")
        if condition == "uniform":
            assert len(rows) == 2
            assert {r["condition"] for r in rows.values()} == {"uniform"}
            for decision_id in rows:
                made = ledger.decision(decision_id)
                assert made.policy == "uniform" and made.propensity == pytest.approx(1 / 6)
                assert made.propensities == pytest.approx(dict.fromkeys(made.propensities, 1 / 6))
                assert len(made.propensities) == 6
            assert ledger.posteriors() == {}
        else:
            assert len(rows) == 1 and row["condition"] == learnt == decision.learn_from
            assert row["propensity"] == pytest.approx(1 / 6)  # a fresh Thompson: all tie
            # The policy learnt the condition's reward, not the transcript's: Beta(1, 1) moved.
            posterior = ledger.posterior(decision.arm)
            assert (posterior.alpha, posterior.beta) == (1.0 + expected, 2.0 - expected)
