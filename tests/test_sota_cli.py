"""``speechbandit sota-emulator``, run as a real subprocess and driven by the real driver."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from speechbandit.cli import build_parser

pytest.importorskip("serial")

from speechbandit.adapters.sota import SotaDriver  # noqa: E402


def start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "speechbandit.cli", "sota-emulator", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("stop_signal", [signal.SIGTERM, signal.SIGINT])
def test_emulator_command_serves_until_signalled(
    stop_signal: signal.Signals, tmp_path: Path
) -> None:
    """The command prints the pty path and socket URL, serves the driver, exits 0 on a signal."""
    link = tmp_path / "ttySota"
    process = start("--tcp", "--link", str(link), "--verbose")
    try:
        assert process.stdout is not None
        port = process.stdout.readline().strip()
        url = process.stdout.readline().strip()
        assert port == str(link) and url.startswith("socket://127.0.0.1:")
        with SotaDriver.open(port, timeout=0.2, retries=5) as sota:
            assert sota.gesture("bow")
        with SotaDriver.open(url, timeout=0.2, retries=5) as sota:
            state = sota.state()
            assert state is not None and state.last_gesture == "bow"
        process.send_signal(stop_signal)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0
    assert "GESTURE bow" in stderr
    assert not link.exists()


def test_emulator_command_reports_bad_options() -> None:
    """An invalid fault probability is a one-line error and exit status 1."""
    process = start("--drop", "2")
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 1
    assert "'drop_replies' must be a number in [0, 1], got 2.0" in stderr


def test_emulator_command_is_listed() -> None:
    """The parser knows the sota-emulator command."""
    args = build_parser().parse_args(["sota-emulator", "--seed", "3", "--noise", "0.5"])
    assert args.seed == 3 and args.noise == 0.5 and callable(args.handler)
