"""``speechbandit console``: devices from the command line, and the server as a real process."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.cli import main
from speechbandit.console import DeviceRegistry, registry_path, serve_in_thread
from speechbandit.console.errors import DeviceError


def _store(tmp_path: Path) -> Path:
    path = tmp_path / "mall.db"
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
        learner.decide()
    return path


def test_add_list_and_remove_devices(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """add-device prints a login URL with a working token once; devices lists; remove ends it."""
    store = _store(tmp_path)
    assert (
        main(
            [
                "console",
                "add-device",
                "entrance",
                "--role",
                "tablet",
                "--store",
                str(store),
                "--url",
                "http://192.168.1.20:8000/",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    match = re.fullmatch(
        r"http://192\.168\.1\.20:8000/login#device=entrance&token=([A-Za-z0-9_-]{43})\n", out.out
    )
    assert match is not None and "shown only once" in out.err
    registry = DeviceRegistry(registry_path(store))
    assert registry.authenticate(match.group(1)).name == "entrance"  # type: ignore[union-attr]
    assert (
        main(["console", "add-device", "entrance", "--role", "tablet", "--store", str(store)]) == 1
    )
    assert "exists" in capsys.readouterr().err
    assert main(["console", "devices", "--store", str(store)]) == 0
    assert capsys.readouterr().out.startswith("entrance\ttablet\t")
    assert main(["console", "remove-device", "entrance", "--store", str(store)]) == 0
    assert registry.authenticate(match.group(1)) is None
    with pytest.raises(DeviceError):
        registry.remove("entrance")
    assert main(["console", "--store", str(tmp_path / "none.db")]) == 1
    assert "does not exist" in capsys.readouterr().err


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
    return port


def test_console_serves_as_a_process(tmp_path: Path) -> None:
    """`speechbandit console --store` serves on 127.0.0.1, refuses anonymous API calls, stops."""
    store = _store(tmp_path)
    port = _free_port()
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "speechbandit.cli",
            "console",
            "--store",
            str(store),
            "--port",
            str(port),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    try:
        deadline = time.monotonic() + 60  # generous: a loaded machine is slow, a pass is not
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/login", timeout=2) as page:
                    assert page.status == 200 and b"token" in page.read()
                break
            except (urllib.error.URLError, ConnectionError):
                assert process.poll() is None, process.communicate()
                assert time.monotonic() < deadline
                time.sleep(0.1)
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/encounter", timeout=2)
        assert refused.value.code == 401
        refused.value.close()
    finally:
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=20)
    assert process.returncode == 0, err
    assert b"no devices yet" in err
    audit = store.with_name("mall.db.console-audit.jsonl").read_text()
    assert '"path": "/api/encounter"' in audit and '"status": 401' in audit


def test_serve_in_thread_starts_and_stops(tmp_path: Path) -> None:
    """serve_in_thread returns a handle whose url answers, and stop() frees the port."""
    from starlette.applications import Starlette
    from starlette.responses import PlainTextResponse
    from starlette.routing import Route

    app = Starlette(routes=[Route("/", lambda request: PlainTextResponse("hi"))])
    handle = serve_in_thread(app, "127.0.0.1", 0)
    try:
        assert re.fullmatch(r"http://127\.0\.0\.1:\d+", handle.url)
        with urllib.request.urlopen(handle.url + "/", timeout=5) as response:
            assert response.read() == b"hi"
    finally:
        handle.stop()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(handle.url + "/", timeout=2)
    with pytest.raises(ValueError):
        serve_in_thread(app, "127.0.0.1", 70000)


def test_add_device_refuses_a_store_in_a_folder_that_does_not_exist(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A --store in a missing folder is a typo: an error, and no folder or file is made."""
    missing = tmp_path / "no-such-folder" / "mall.db"
    args = ["console", "add-device", "t", "--role", "tablet", "--store", str(missing)]
    assert main(args) == 1
    error = capsys.readouterr().err
    assert "--store" in error and "does not exist" in error
    assert list(tmp_path.iterdir()) == []


def test_devices_are_added_before_the_robot_s_first_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """As docs/console.md says: add the devices, then the robot creates the store, and the
    device's printed link logs in over real HTTP."""
    store = tmp_path / "mall.db"
    args = ["console", "add-device", "entrance", "--role", "tablet", "--store", str(store)]
    assert main(args) == 0
    link = capsys.readouterr().out.strip()
    assert not store.exists() and registry_path(store).exists()
    assert main(["console", "devices", "--store", str(store)]) == 0
    assert capsys.readouterr().out.startswith("entrance\ttablet\t")
    assert main(["console", "--store", str(store)]) == 1  # serving still needs the store
    assert "run it first" in capsys.readouterr().err
    from speechbandit.console import Console, create_app

    with Learner.open(store, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:  # the robot
        app = create_app(Console(learner), DeviceRegistry(registry_path(store)))
        with serve_in_thread(app) as handle:
            fragment = dict(part.split("=", 1) for part in link.split("#", 1)[1].split("&"))
            assert fragment["device"] == "entrance"
            form = urllib.parse.urlencode(fragment).encode()
            request = urllib.request.Request(f"{handle.url}/login", data=form, method="POST")
            browser = urllib.request.build_opener(urllib.request.HTTPCookieProcessor())
            with browser.open(request, timeout=10) as response:
                assert response.status == 200 and response.url.endswith("/tablet")
