"""``speechbandit simulate``: the issue's command, reproducibility, files, errors, progress bar."""

from __future__ import annotations

import contextlib
import io
import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from speechbandit.cli import main
from speechbandit.cli.simulate import ProgressBar

TIMING = {"seconds", "decisions_per_second"}


def _run(*args: str) -> dict[str, object]:
    command = [sys.executable, "-m", "speechbandit.cli", "simulate", *args]
    done = subprocess.run(command, capture_output=True, text=True, timeout=60, check=True)
    assert done.stderr == ""  # not a terminal: no progress bar
    summary: dict[str, object] = json.loads(done.stdout)
    return summary


def test_the_issues_command_is_reproducible() -> None:
    """`simulate --reward R_u --replications 1000 --seed 1 --json` gives the same numbers twice."""
    first = _run("--reward", "R_u", "--replications", "1000", "--seed", "1", "--json")
    second = _run("--reward", "R_u", "--replications", "1000", "--seed", "1", "--json")
    assert {k: v for k, v in first.items() if k not in TIMING} == {
        k: v for k, v in second.items() if k not in TIMING
    }
    assert first["best_arm"] == "FC" and first["most_chosen_arm"] in {"FC", "FD"}
    assert first["replications"] == 1000 and first["total_rounds"] == 480
    chosen = first["chosen_rate"]
    assert isinstance(chosen, dict) and sum(chosen.values()) == pytest.approx(1.0)
    assert isinstance(first["decisions_per_second"], float) and first["decisions_per_second"] > 0
    assert isinstance(first["mean_regret"], float) and isinstance(
        first["mean_cumulative_reward"], float
    )


def test_every_flag_is_honoured(tmp_path: Path) -> None:
    """Policy, source, cold start, rounds, forgetting, workers and --out all take effect."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(
            [
                "simulate",
                "--reward",
                "R_t",
                "--source",
                "thompson",
                "--policy",
                "thompson",
                "--pulls-per-arm",
                "2",
                "--rounds",
                "50",
                "--replications",
                "30",
                "--seed",
                "4",
                "--forgetting",
                "0.99",
                "--workers",
                "2",
                "--out",
                str(tmp_path / "run"),
                "--json",
            ]
        )
    assert status == 0
    summary = json.loads(out.getvalue())
    assert summary["total_rounds"] == 62 and summary["options"] == {"forgetting": 0.99}
    assert summary["workers"] == 2 and summary["source"] == "thompson"
    assert summary["best_arm"] == "FD"  # 70/117 edges SC's 118/198 in the Thompson table
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"summary.json", "table.csv", "bands.csv"} <= files
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return
    assert {"cumulative_reward.png", "arm_share.png"} <= files


def test_text_report_shows_the_table() -> None:
    """Without --json the command prints the Table 2 layout and the headline numbers."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(["simulate", "--policy", "ucb1", "--replications", "20", "--seed", "2"])
    text = out.getvalue()
    assert status == 0
    assert "succ. rate %" in text and "\nFC " in text and "mean regret" in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policy", "uniform", "--forgetting", "0.9"], "--forgetting applies"),
        (["--forgetting", "1.5"], "'forgetting' must be"),
        (["--forgetting", "nan"], "'forgetting' must be"),
    ],
)
def test_bad_values_exit_1_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    """Values argparse cannot check exit with status 1 and a message on stderr."""
    assert main(["simulate", "--replications", "5", *args]) == 1
    assert message in capsys.readouterr().err


@pytest.mark.parametrize(
    "args",
    [["--reward", "R_x"], ["--replications", "0"], ["--rounds", "-4"], ["--workers", "0"]],
)
def test_argparse_refuses_bad_flags(args: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """Unknown rewards and non-positive counts are refused before anything runs (status 2)."""
    with pytest.raises(SystemExit) as exit_info:
        main(["simulate", *args])
    assert exit_info.value.code == 2
    assert "simulate" in capsys.readouterr().err


def _on_a_terminal(delay: float) -> str:
    leader, follower = os.openpty()
    try:
        with open(follower, "w", closefd=False) as terminal:
            bar = ProgressBar(terminal, delay=delay, width=10)
            bar(0.0)
            bar(0.5)
            bar(0.5)  # same percentage: no redraw
            bar(1.0)
            bar.close()
            terminal.write("end")
        # A pty may hand the bytes over in pieces: read until the marker arrives.
        written = b""
        deadline = time.monotonic() + 60  # generous: a loaded machine is slow, a pass is not
        while not written.endswith(b"end") and time.monotonic() < deadline:
            ready, _, _ = select.select([leader], [], [], 0.1)
            if ready:
                written += os.read(leader, 4096)
        return written.decode()
    finally:
        os.close(leader)
        os.close(follower)


def test_progress_bar_draws_on_a_terminal_only() -> None:
    """On a real pseudo-terminal the bar redraws with \\r and clears; elsewhere it is silent."""
    written = _on_a_terminal(delay=0.0)
    assert written.count("simulating") == 3  # 0%, 50%, 100%
    assert "[#####-----]  50%" in written and "100%" in written
    assert written.endswith("\rend")  # cleared
    assert _on_a_terminal(delay=3600.0) == "end"  # a run shorter than the delay shows nothing
    quiet = io.StringIO()
    bar = ProgressBar(quiet, delay=0.0)
    bar(0.5)
    bar.close()
    assert quiet.getvalue() == ""


def test_the_old_cold_start_flag_still_works_with_a_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--cold-start is --pulls-per-arm's deprecated spelling: same run, a DeprecationWarning."""
    with pytest.warns(DeprecationWarning, match="--pulls-per-arm"):
        assert (
            main(
                [
                    "simulate",
                    "--cold-start",
                    "2",
                    "--rounds",
                    "3",
                    "--replications",
                    "2",
                    "--seed",
                    "1",
                    "--json",
                ]
            )
            == 0
        )
    captured = capsys.readouterr()
    assert json.loads(captured.out)["total_rounds"] == 15
    assert "--cold-start is deprecated" in captured.err
