"""``speechbandit demo --context``: the paper's contextual population through the real loop."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from speechbandit import SPEECH_ARMS, LogisticThompson
from speechbandit.context import PAPER_CONTEXT, AskDirectionDetector
from speechbandit.demo import VisitorContext, VisitorPopulation, run_demo, summary
from speechbandit.ledger import Learner, interactions


def test_demo_context_reaches_the_robot_through_its_context_source(tmp_path: Path) -> None:
    """What a visitor shows arrives from the source, ask_direction from their first words."""
    result = run_demo(tmp_path, visitors=60, seed=5, report=False, audio_encounters=0, context=True)
    rows = interactions(result.store)
    assert len(rows) == 60
    population = VisitorPopulation(seed=5)  # the same visitors, in the same order
    truth = [population.arrive().context for _ in range(60)]
    detector = AskDirectionDetector()
    turns = [json.loads(line) for line in (tmp_path / "transcripts.jsonl").read_text().splitlines()]
    agree = 0
    for row, visitor, turn in zip(rows, truth, turns, strict=True):
        for name in VisitorContext.SEEN:
            assert row[name] == visitor[name]
        first = next(t["text"] for t in turn["turns"] if t["speaker"] == "user")
        assert row["ask_direction"] == detector.context(first)["ask_direction"]
        agree += row["ask_direction"] == visitor["ask_direction"]
    assert agree >= 40  # the detector hears most route questions
    with Learner.open(result.store, readonly=True) as learner:
        assert isinstance(learner.policy.policy, LogisticThompson)  # after the cold start
    labels = set(result.context_arms)
    assert sum(count for _, count in result.context_arms.values()) == 60
    assert {arm for arm, _ in result.context_arms.values()} <= {a.name for a in SPEECH_ARMS}
    names = PAPER_CONTEXT.names
    assert labels == {", ".join(f"{n}={row[n]}" for n in names) for row in rows}
    text = summary(result)
    assert "the visitors' context (logistic Thompson sampling)" in text
    assert "learnt policy per context" in text
    label, (arm, count) = next(iter(result.context_arms.items()))
    assert f"  {label}: {arm} ({count})" in text


def test_demo_without_context_keeps_the_context_free_policy(tmp_path: Path) -> None:
    result = run_demo(tmp_path, visitors=8, seed=5, report=False, audio_encounters=0)
    assert result.context_arms == {} and "learnt policy per context" not in summary(result)


def test_demo_context_command_prints_the_arm_of_each_context(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "demo", "--context", "--visitors", "40"]
        + ["--no-report", "--audio", "0", "--out", str(tmp_path / "demo")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "learning from R_u and the visitors' context" in done.stdout
    assert "learnt policy per context" in done.stdout
    assert "crowd=" in done.stdout and "motivation=" in done.stdout
