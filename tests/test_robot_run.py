"""``speechbandit run``: the config file, checked key by key, and the command as a subprocess."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import pytest

from speechbandit.adapters.sota import SotaEmulator
from speechbandit.ledger import interactions
from speechbandit.robot.config import ConfigError, load_config, parse_config

DOCS = Path(__file__).resolve().parent.parent / "docs" / "robot.md"


def example_toml() -> str:
    """The first TOML block of docs/robot.md."""
    match = re.search(r"```toml\n(.*?)```", DOCS.read_text("utf-8"), re.S)
    assert match is not None
    return match.group(1)


def write_config(tmp_path: Path, port: str | None, **replace: str) -> Path:
    text = example_toml()
    if port is None:
        text = re.sub(r"\[robot\].*?\n\n", "", text, flags=re.S)
    else:
        text = text.replace('port = "/dev/ttyUSB0"', f'port = "{port}"')
    for old, new in replace.items():
        text = text.replace(old, new)
    path = tmp_path / "robot.toml"
    path.write_text(text, "utf-8")
    return path


def run(config: Path, stdin: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config), *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_the_documented_example_config_loads(tmp_path: Path) -> None:
    """docs/robot.md's robot.toml parses, with its paths taken from the file's directory."""
    config = load_config(write_config(tmp_path, "/dev/ttyUSB0"))
    assert config.store == tmp_path / "sota-mall.db"
    assert config.robot_port == "/dev/ttyUSB0" and config.learn_from == "R_u"
    assert config.rates == {"slow": 0.8, "normal": 1.2, "fast": 1.6}
    assert config.greetings["concise"] == "Hello! Can I help you?"
    assert config.reward_timeout == 600.0 and config.pulls_per_arm == 5 == config.cold_start
    assert config.policy_kind == "thompson"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({}, r"\[store\] path: is required"),
        (
            {"store": {"path": "x.txt"}},
            r"\[store\] path: must end in \.db or \.sqlite or \.sqlite3 or \.jsonl",
        ),
        ({"store": {"path": "a.db", "pth": 1}}, r"\[store\] pth: unknown key"),
        ({"store": {"path": "a.db"}, "robto": {}}, r"\[robto\]: unknown table"),
        ({"store": {"path": "a.db"}, "speech": {"engine": "espek"}}, r"\[speech\] engine: must be"),
        (
            {"store": {"path": "a.db"}, "policy": {"pulls_per_arm": -1}},
            r"\[policy\] pulls_per_arm: must be a whole number in \[0, 1000000\], got -1",
        ),
        (
            {"store": {"path": "a.db"}, "policy": {"forgetting": 0}},
            r"forgetting: must be a number in \(0, 1\]",
        ),
        ({"store": {"path": "a.db"}, "policy": {"arms": ["SC", "XX"]}}, r"\[policy\] arms: 'XX'"),
        ({"store": {"path": "a.db"}, "policy": {"seed": "7"}}, r"\[policy\] seed: must be a whole"),
        ({"store": {"path": "a.db"}, "robot": {"timeout": True}}, r"\[robot\] timeout: must be"),
        (
            {"store": {"path": "a.db"}, "speech": {"rates": {"slow": 3}}},
            r"\[speech\] rates\.slow: ",
        ),
        ({"store": {"path": "a.db"}, "responder": {"kind": "openai"}}, r"\[responder\] model"),
        (
            {"store": {"path": "a.db", "learn_from": "R_u"}, "rewards": {"rating": False}},
            r"learn_from: R_u has no source",
        ),
        (
            {"store": {"path": "a.db"}, "rewards": {"observers": [{"signal": "R_c"}]}},
            r"\[rewards\] observers: R_c comes from observers: set closure = \"observers\"",
        ),
        (
            {"store": {"path": "a.db"}, "rewards": {"observers": [{"signal": "R_x", "x": 1}]}},
            r"observers\[0\]\.x: unknown key",
        ),
        ({"store": {"path": "a.db"}, "greetings": {"concise": ""}}, r"\[greetings\] concise"),
    ],
)
def test_config_errors_name_the_key_and_the_problem(data: dict[str, Any], message: str) -> None:
    """Each bad config raises ConfigError whose message names the key."""
    with pytest.raises(ConfigError, match=message):
        parse_config(data, base=".")


def test_observers_config_builds_majority_votes() -> None:
    """[[rewards.observers]] with closure off gives R_c to three named observers."""
    text = """
[store]
path = "a.db"
learn_from = "R_c"
[rewards]
closure = false
[[rewards.observers]]
signal = "R_c"
names = ["A", "B", "C"]
"""
    config = parse_config(tomllib.loads(text), base=".")
    (vote,) = config.observers
    assert vote.signal == "R_c" and vote.voters == 3 and config.closure is None


def test_bad_toml_and_missing_file_are_config_errors(tmp_path: Path) -> None:
    """Unparsable TOML and a missing file raise ConfigError naming the file."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[store\npath = 1", "utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "missing.toml")


SESSION = """/visitor crowd=no group=single ask_direction=yes
Where are the toilets?
Thank you, bye!

/rate 7
Hello
Where is the bookshop?
How do I get there?
/bye
/rate 3
"""


def test_run_drives_the_emulated_robot_and_resumes_the_store(tmp_path: Path) -> None:
    """Two encounters over the emulator's pty are stored with every signal; a rerun resumes."""
    with SotaEmulator.on_pty() as emulator:
        config = write_config(tmp_path, emulator.port)
        first = run(config, SESSION)
        assert first.returncode == 0, first.stderr
        gestures = emulator.state.gestures
        second = run(config, "Where can I buy sneakers?\nThanks!\n")
        assert second.returncode == 0, second.stderr
    assert "created, 0 decisions" in first.stdout and "robot: The toilets" in first.stdout
    assert "resumed, 2 decisions" in second.stdout
    assert gestures  # the real driver moved the emulated robot
    rows = interactions(tmp_path / "sota-mall.db")
    assert len(rows) == 3
    assert [(r["R_c"], r["R_t"], r["R_u"], r["rating"]) for r in rows[:2]] == [
        (1.0, 1.0, 1.0, 7.0),
        (0.0, 1.0, 0.0, 3.0),
    ]
    assert rows[0]["crowd"] == "no" and rows[0]["ask_direction"] == "yes"
    assert rows[2]["R_c"] == 1.0 and rows[2]["R_u"] is None
    assert len(list((tmp_path / "audio").glob("*.wav"))) >= 6
    logged = (tmp_path / "transcripts.jsonl").read_text("utf-8").splitlines()
    assert len(logged) == 3 and '"text": "Where are the toilets?"' in logged[0]


def test_run_reports_a_config_error_with_exit_status_1(tmp_path: Path) -> None:
    """A config error is printed, naming the key, and nothing is created."""
    config = write_config(tmp_path, None, **{'engine = "espeak"': 'engine = "espek"'})
    done = run(config, "")
    assert done.returncode == 1
    refusal = "[speech] engine: must be one of espeak, google, openjtalk, none; got 'espek'"
    assert refusal in done.stderr
    assert not (tmp_path / "sota-mall.db").exists()


def read_until(stream: Any, marker: str, timeout: float = 20.0) -> str:
    """Read ``stream`` (a pipe) until ``marker`` appears."""
    seen = ""
    deadline = time.monotonic() + timeout
    fd = stream.fileno()
    while marker not in seen:
        left = deadline - time.monotonic()
        assert left > 0, f"no {marker!r} in {seen!r}"
        ready, _, _ = select.select([fd], [], [], left)
        if ready:
            chunk = os.read(fd, 4096).decode()
            assert chunk, f"end of output before {marker!r}: {seen!r}"
            seen += chunk
    return seen


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_closes_the_encounter_and_the_store_cleanly(tmp_path: Path, signum: int) -> None:
    """SIGINT/SIGTERM mid-encounter stores its rewards, releases the store and exits 130."""
    config = write_config(tmp_path, None)
    process = subprocess.Popen(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert process.stdin is not None and process.stdout is not None
        read_until(process.stdout, "created")
        process.stdin.write(b"Where are the toilets?\nThank you!\n")
        process.stdin.flush()
        read_until(process.stdout, "welcome")  # the robot answered the thanks
        process.send_signal(signum)
        assert process.wait(timeout=20) == 130
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pipe in (process.stdin, process.stdout, process.stderr):
            if pipe is not None:
                pipe.close()
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row["R_c"] == 1.0 and row["R_t"] == 1.0
    again = run(config, "")  # the lock was released: the store opens again
    assert again.returncode == 0 and "resumed, 1 decision," in again.stdout


def test_a_changed_policy_section_is_refused_when_resuming(tmp_path: Path) -> None:
    """Resuming with another forgetting factor is an error naming it, unless replace = true."""
    config = write_config(tmp_path, None)
    assert run(config, "Hello\n").returncode == 0
    changed = write_config(tmp_path, None, **{"forgetting = 1.0": "forgetting = 0.9"})
    done = run(changed, "")
    assert done.returncode == 1
    assert "[policy]: does not describe" in done.stderr
    assert "forgetting: stored 1.0, configured 0.9" in done.stderr
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row["R_t"] == 0.0
    replaced = write_config(
        tmp_path, None, **{"forgetting = 1.0": "forgetting = 0.9\nreplace = true"}
    )
    assert run(replaced, "Hello\n").returncode == 0
    assert len(interactions(tmp_path / "sota-mall.db")) == 2


class ChatServer:
    """A loopback OpenAI-compatible server: /v1/chat/completions answers, recording requests."""

    def __init__(self) -> None:
        import json
        import threading
        from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

        self.requests: list[dict[str, Any]] = []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                owner.requests.append(body)
                reply = {
                    "id": "chatcmpl-1",
                    "object": "chat.completion",
                    "created": 0,
                    "model": body["model"],
                    "choices": [
                        {
                            "index": 0,
                            "message": {"role": "assistant", "content": "Second floor, left."},
                            "finish_reason": "stop",
                        }
                    ],
                }
                data = json.dumps(reply).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, format: str, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, args=(0.05,))
        self.thread.start()
        self.base_url = f"http://127.0.0.1:{self.server.server_port}/v1"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()
        self.thread.join()


def test_an_openai_responder_config_talks_to_a_local_server(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """kind = "openai" with a base_url asks the local server, at the arm's verbosity."""
    pytest.importorskip("openai")
    for name in ("OPENAI_API_KEY", "OPENAI_BASE_URL"):
        monkeypatch.delenv(name, raising=False)
    server = ChatServer()
    try:
        text = f"""
[store]
path = "gpt.db"
[speech]
engine = "none"
[responder]
kind = "openai"
model = "local-model"
base_url = "{server.base_url}"
timeout = 5
max_retries = 0
"""
        (tmp_path / "robot.toml").write_text(text, "utf-8")
        with load_config(tmp_path / "robot.toml").open() as deployment:
            with deployment.robot.begin() as encounter:
                encounter.greet()
                reply = encounter.hear("Where is the bookshop?")
    finally:
        server.close()
    assert reply == "Second floor, left."
    (request,) = server.requests
    assert request["model"] == "local-model"
    instruction = request["messages"][0]["content"]
    expected = "concise" if encounter.arm.verbosity == "concise" else "detailed"  # type: ignore[attr-defined]
    assert expected in instruction.lower()


def test_a_robot_that_cannot_be_opened_stops_run_before_any_store_is_made(tmp_path: Path) -> None:
    """A port that does not exist is reported with exit status 1, and no store is created."""
    config = write_config(tmp_path, str(tmp_path / "no-such-tty"))
    done = run(config, "Hello\n")
    assert done.returncode == 1 and "no-such-tty" in done.stderr
    assert not (tmp_path / "sota-mall.db").exists()


def test_run_takes_observer_votes_from_stdin(tmp_path: Path) -> None:
    """With R_c given to observers, /vote lines decide it by majority and the policy learns it."""
    text = """
[store]
path = "votes.db"
learn_from = "R_c"
[speech]
engine = "none"
[rewards]
closure = false
[[rewards.observers]]
signal = "R_c"
names = ["A", "B", "C"]
"""
    config = tmp_path / "robot.toml"
    config.write_text(text, "utf-8")
    session = "Where is the cafe?\nThanks!\n\n/vote A success\n/vote A success\n/vote D failure\n"
    session += "/vote B success\nHello\n\n/vote A failure\n/vote C failure\n/vote x maybe\n"
    done = run(config, session)
    assert done.returncode == 0, done.stderr
    assert "not one of this ballot's observers" in done.stdout
    assert regex_count(r"= reward R_c=\S+ for \w+ \(observers\)", done.stdout) == 2
    assert "/vote takes VOTER success|failure" in done.stdout
    first, second = interactions(tmp_path / "votes.db")
    assert first["R_c"] == 1.0 and second["R_c"] == 0.0
    assert first["R_t"] == 1.0 and second["R_t"] == 0.0


def regex_count(pattern: str, text: str) -> int:
    return len(re.findall(pattern, text))


def test_run_serves_the_console_and_the_tablet_rates_the_encounter_that_ended(
    tmp_path: Path,
) -> None:
    """run --console shares the robot's learner: a tablet rating over HTTP reaches the store."""
    import re as regex

    httpx = pytest.importorskip("httpx2")
    from speechbandit.console import DeviceRegistry, registry_path

    config = write_config(tmp_path, None)
    token = DeviceRegistry(registry_path(tmp_path / "sota-mall.db"), create=True).add(
        "entrance", "tablet"
    )
    process = subprocess.Popen(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config)]
        + ["--console", "127.0.0.1:0"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert process.stdin is not None and process.stdout is not None
        seen = read_until(process.stdout, "created")
        url = regex.search(r"= console on (http://\S+)", seen)
        assert url is not None, seen
        process.stdin.write(b"Where are the toilets?\nThank you!\n\n")
        process.stdin.flush()
        seen = read_until(process.stdout, " closed: ")
        ended = regex.search(r"encounter (\w+) closed", seen)
        assert ended is not None
        with httpx.Client(base_url=url.group(1), follow_redirects=True) as tablet:
            assert tablet.post("/login", data={"token": token}).status_code == 200
            page = tablet.get("/tablet").text
            csrf = regex.search(r'name="csrf" content="([0-9a-f]+)"', page)
            assert csrf is not None
            form = {"decision": ended.group(1), "rating": "7", "csrf": csrf.group(1)}
            assert tablet.post("/api/rate", data=form).status_code == 200
        # run echoes the tablet's rating too, though it came through the console
        read_until(process.stdout, f"= reward R_u=1 for {ended.group(1)} (tablet)")
        process.stdin.close()
        assert process.wait(timeout=20) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pipe in (process.stdout, process.stderr):
            if pipe is not None:
                pipe.close()
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row["R_u"] == 1.0 and row["rating"] == 7.0 and row["R_c"] == 1.0


def test_run_refuses_two_places_counting_observers_votes(tmp_path: Path) -> None:
    """--console counts the config's one observed signal on its page; two are refused at once."""
    config = write_config(tmp_path, None, **{'turns = "transcript"': 'turns = "observers"'})
    one = run(config, "hello\n\n", "--console", "127.0.0.1:0")
    assert one.returncode == 0, one.stderr
    assert "= console on" in one.stdout and "R_t_transcript=" in one.stdout
    config.write_text(
        config.read_text("utf-8").replace('closure = "transcript"', 'closure = "observers"'),
        "utf-8",
    )
    two = run(config, "hello\n\n", "--console", "127.0.0.1:0")
    assert two.returncode == 1, two.stderr
    assert "observers for R_c, R_t" in two.stderr
    assert "encounter" not in two.stdout


def test_a_store_path_in_a_missing_folder_is_refused(tmp_path: Path) -> None:
    """A mistyped [store] path is a config error; no folder or store is made."""
    config = write_config(tmp_path, None, **{'path = "sota-mall.db"': 'path = "typo/sota-mall.db"'})
    result = run(config, "")
    assert result.returncode == 1 and "[store] path" in result.stderr, result.stderr
    assert not (tmp_path / "typo").exists()
