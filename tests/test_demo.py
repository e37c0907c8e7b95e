"""``speechbandit demo``: the whole study offline, through the real loop, as a subprocess too."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from speechbandit.demo import run_demo, summary
from speechbandit.errors import InvalidArgumentError, UnavailableError
from speechbandit.ledger import interactions
from speechbandit.rewards import ConversationClosure, MinTurns
from speechbandit.robot import Robot, SotaVoice, SynthesizerVoice


def test_demo_stores_every_encounter_with_all_its_signals(tmp_path: Path) -> None:
    """Every visitor is a decision with R_u, rating, R_c, R_t and context; cold start first."""
    result = run_demo(tmp_path, reward="R_c", visitors=40, seed=3, report=False, audio_encounters=2)
    rows = interactions(result.store)
    assert len(rows) == 40
    assert all(row["condition"] == "R_c" for row in rows)
    assert [row["phase"] for row in rows] == ["cold_start"] * 30 + ["bandit"] * 10
    assert sorted(row["arm"] for row in rows[:30]) == sorted(
        ["SC", "SD", "NC", "ND", "FC", "FD"] * 5
    )
    for row in rows:
        assert row["R_u"] == (1.0 if row["rating"] >= 6 else 0.0)
        assert row["R_c"] in (0.0, 1.0) and row["R_t"] in (0.0, 1.0)
        assert row["crowd"] in ("yes", "no") and row["group"] in ("group", "single")
        assert row["motivation"] in ("function", "experiment", "curiosity", "education")
    assert result.wav_files >= 2  # the first two encounters were spoken
    assert result.counts["R_c"] == {
        arm: (
            sum(r["arm"] == arm for r in rows),
            sum(r["arm"] == arm and r["R_c"] == 1.0 for r in rows),
        )
        for arm in ("SC", "SD", "NC", "ND", "FC", "FD")
    }
    assert result.problems == 0
    assert "learning from R_c" in summary(result)
    lines = (tmp_path / "transcripts.jsonl").read_text("utf-8").splitlines()
    logged = [json.loads(line) for line in lines]
    assert [e["decision_id"] for e in logged] == [row["decision_id"] for row in rows]
    closure = ConversationClosure()
    for entry, row in zip(logged, rows, strict=True):
        assert entry["turns"][0]["speaker"] == "robot" and entry["arm"] == row["arm"]
        turns = [(t["speaker"], t["text"]) for t in entry["turns"]]
        assert entry["rewards"]["R_c"] == row["R_c"] == closure.reward(turns)


def test_demo_rewards_agree_with_the_transcripts(tmp_path: Path) -> None:
    """The stored R_c and R_t are the reward sources' values on each encounter's turn log."""
    encounters = []

    def hook(robot: Robot, index: int) -> None:
        if robot.last is not None:
            encounters.append(robot.last)

    result = run_demo(tmp_path, visitors=25, seed=4, report=False, robot_hook=hook)
    by_id = {row["decision_id"]: row for row in interactions(result.store)}
    closure, turns = ConversationClosure(), MinTurns(2)
    assert len(encounters) == 24
    for encounter in encounters:
        assert encounter is not None
        row = by_id[encounter.decision_id]
        assert row["R_c"] == closure.reward(encounter.transcript)
        assert row["R_t"] == turns.reward(encounter.transcript)


def test_demo_survives_adapters_failing_mid_run(tmp_path: Path) -> None:
    """A TTS that goes down and a robot unplugged mid-run degrade encounters; none is lost."""

    class Down:
        def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> object:
            raise UnavailableError("TTS down", component="synthesizer")

        def close(self) -> None:
            pass

    def hook(robot: Robot, index: int) -> None:
        voice = robot.voice
        assert isinstance(voice, SotaVoice) and isinstance(voice.inner, SynthesizerVoice)
        if index == 3:
            voice.inner.synthesizer = Down()  # type: ignore[assignment]
        if index == 5:
            voice.driver._port.close()  # the line dies under the driver

    result = run_demo(
        tmp_path, visitors=12, seed=5, report=False, audio_encounters=-1, robot_hook=hook
    )
    rows = interactions(result.store)
    assert len(rows) == 12 and all(
        row["R_t"] is not None and row["R_u"] is not None for row in rows
    )
    assert result.problems >= 9


def test_demo_checks_its_arguments(tmp_path: Path) -> None:
    """Bad reward names and counts are refused before anything is written."""
    with pytest.raises(InvalidArgumentError, match="reward"):
        run_demo(tmp_path / "a", reward="R_x")
    with pytest.raises(InvalidArgumentError, match="visitors"):
        run_demo(tmp_path / "b", visitors=0)
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_demo_command_runs_end_to_end_and_writes_the_report(tmp_path: Path) -> None:
    """`speechbandit demo` as a subprocess: summary on screen, ledger, WAVs and report in --out."""
    out = tmp_path / "demo"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "speechbandit.cli",
            "demo",
            "--visitors",
            "60",
            "--seed",
            "2",
            "--reward",
            "R_t",
            "--out",
            str(out),
            "--audio",
            "3",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "winner:" in done.stdout and "learning from R_t" in done.stdout
    for signal in ("R_u", "R_c", "R_t"):
        assert f"  {signal} (" in done.stdout
    assert (out / "ledger.db").exists() and list((out / "audio").glob("*.wav"))
    report = out / "report"
    assert (report / "report.md").exists() and (report / "posteriors.png").exists()
    with (report / "descriptive.csv").open() as handle:
        table = list(csv.DictReader(handle))
    assert {row["condition"] for row in table} == {"R_t"}
    assert sum(int(row["n"]) for row in table) == 60
    assert done.stderr == ""  # no progress bar when stderr is not a terminal


def test_the_progress_bar_shows_on_a_terminal_only(tmp_path: Path) -> None:
    """A TTY stream gets the bar (and it is cleared at the end); a plain stream gets nothing."""
    import io

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    terminal, plain = Terminal(), io.StringIO()
    run_demo(
        tmp_path / "a",
        visitors=8,
        pulls_per_arm=1,
        report=False,
        audio_encounters=0,
        progress=terminal,
    )
    run_demo(
        tmp_path / "b",
        visitors=8,
        pulls_per_arm=1,
        report=False,
        audio_encounters=0,
        progress=plain,
    )
    assert "8/8" in terminal.getvalue() and terminal.getvalue().endswith("\r")
    assert plain.getvalue() == ""


def test_demo_never_replaces_a_store_it_did_not_write(tmp_path: Path) -> None:
    """A folder holding someone's ledger is refused untouched; a demo's own output is replaced."""
    deployment = tmp_path / "deployment"
    deployment.mkdir()
    (deployment / "ledger.db").write_bytes(b"a real robot's store")
    with pytest.raises(InvalidArgumentError, match="no demo wrote"):
        run_demo(deployment, visitors=6, report=False, audio_encounters=0)
    assert (deployment / "ledger.db").read_bytes() == b"a real robot's store"
    first = run_demo(tmp_path / "demo", visitors=6, report=False, audio_encounters=0)
    again = run_demo(tmp_path / "demo", visitors=6, report=False, audio_encounters=0)
    assert first.store == again.store and again.store.exists()


def test_demo_all_runs_the_four_conditions_through_the_loop_into_one_folder(
    tmp_path: Path,
) -> None:
    """`demo --reward all`: R_u, R_c, R_t and uniform, one standard ledger each, one --out."""
    out = tmp_path / "study"
    done = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "demo", "--reward", "all"]
        + ["--visitors", "36", "--cold-start", "1", "--audio", "0", "--no-report"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert done.returncode == 0, done.stderr
    for condition in ("R_u", "R_c", "R_t", "uniform"):
        assert f"== {condition}\n" in done.stdout
        rows = interactions(out / condition / "ledger.db")
        assert len(rows) == 36 and {row["condition"] for row in rows} == {condition}
        assert all(row[s] is not None for row in rows for s in ("R_u", "R_c", "R_t", "rating"))
    assert "choosing uniformly (the baseline)" in done.stdout
    uniform = interactions(out / "uniform" / "ledger.db")
    assert all(row["propensity"] == pytest.approx(1 / 6) for row in uniform)
    again = subprocess.run(  # a second run replaces the demo's own output
        [sys.executable, "-m", "speechbandit.cli", "demo", "--reward", "all"]
        + ["--visitors", "6", "--cold-start", "1", "--audio", "0", "--no-report"]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert again.returncode == 0, again.stderr
    assert len(interactions(out / "R_c" / "ledger.db")) == 6
