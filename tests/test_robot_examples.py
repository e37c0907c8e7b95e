"""examples/text_robot.py and examples/robot.toml: the files the docs point to, run as they are."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from speechbandit.ledger import interactions
from speechbandit.robot.config import load_config

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def run_text_robot(store: Path, stdin: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "text_robot.py"), str(store)],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_the_text_robot_speaks_learns_from_ratings_and_resumes(tmp_path: Path) -> None:
    """A non-Sota robot in under 30 lines: prints its speech, learns from 1-7, resumes."""
    source = (EXAMPLES / "text_robot.py").read_text("utf-8")
    assert len(source.splitlines()) < 30 and "Sota" not in source.split('"""')[2]
    store = tmp_path / "text.db"
    first = run_text_robot(store, "Where are the toilets?\nThanks, bye!\n7\nHello\n3\n")
    assert first.startswith("0 visitors so far")
    assert re.search(r"robot \((slow|normal|fast), (concise|detailed)\): The toilets are", first)
    assert "learnt R_u=1.0" in first and "learnt R_u=0.0" in first
    second = run_text_robot(store, "Is there a bookshop?\n\n")
    assert second.startswith("2 visitors so far")
    rows = interactions(store)
    assert [row["rating"] for row in rows] == [7.0, 3.0, None]
    assert [row["R_u"] for row in rows] == [1.0, 0.0, None]


def test_examples_robot_toml_is_the_config_docs_robot_md_describes(tmp_path: Path) -> None:
    """examples/robot.toml is the first TOML block of docs/robot.md, and it loads."""
    docs = (ROOT / "docs" / "robot.md").read_text("utf-8")
    block = re.search(r"```toml\n(.*?)```", docs, re.S)
    assert block is not None
    text = (EXAMPLES / "robot.toml").read_text("utf-8")
    assert text == block.group(1)
    copy = tmp_path / "robot.toml"
    copy.write_text(text, "utf-8")
    config = load_config(copy)
    assert config.store == tmp_path / "sota-mall.db" and config.pulls_per_arm == 5
    assert config.persona.place == "Sakura Mall" and config.silence_timeout.first == 15.0
