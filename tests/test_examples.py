"""Every script in examples/ runs, is short, and says what it shows; robot.toml loads.

Each script runs in a fresh folder as a user would run it (``python examples/X.py``), with
a short conversation on stdin for the ones that talk. examples/downstream/ is a downstream
project: its own test suite, built on speechbandit.testing, passes.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
VISITOR = "Hello!\nWhere is the bookshop?\nThank you, bye!\n6\n"


def run(argv: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "PYTHONWARNINGS": "error"}
    env.pop("CI", None)  # the downstream suite's Hypothesis settings are its own
    return subprocess.run(
        argv, cwd=cwd, env=env, input=VISITOR, capture_output=True, text=True, timeout=timeout
    )


def test_the_examples_are_there() -> None:
    names = {path.name for path in SCRIPTS}
    assert {"simulate_study.py", "report_from_log.py"} <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=[path.name for path in SCRIPTS])
def test_example_is_short_and_documented(script: Path) -> None:
    source = script.read_text(encoding="utf-8")
    assert len(source.splitlines()) < 60, f"{script.name} has 60 lines or more"
    assert ast.get_docstring(ast.parse(source)), f"{script.name} does not say what it shows"


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=[path.name for path in SCRIPTS])
def test_example_runs(script: Path, tmp_path: Path) -> None:
    done = run([sys.executable, str(script)], tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip(), f"{script.name} printed nothing"


def test_robot_toml_loads_with_the_config_loader() -> None:
    """examples/robot.toml (the one docs/robot.md describes) is a valid robot.toml."""
    path = EXAMPLES / "robot.toml"
    if not path.exists():
        pytest.skip("examples/robot.toml is not written yet")
    from speechbandit.robot.config import load_config

    load_config(path)


@pytest.mark.slow
def test_the_downstream_project_passes_its_tests(tmp_path: Path) -> None:
    """A custom policy and reward source, checked by speechbandit.testing, in its own suite."""
    tests = EXAMPLES / "downstream" / "test_my_robot.py"
    assert len(tests.read_text(encoding="utf-8").splitlines()) < 40
    done = run([sys.executable, "-m", "pytest", "-q"], EXAMPLES / "downstream")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "3 passed" in done.stdout
