"""A whole study from docs/study-design.md alone: schedule -> run -> report PDF (issue 25).

The config and the commands are read from the page, and run as a user would, on scripted
visitors: two conditions (a composite reward learnt by a contextual policy, and uniform
sampling), block by block, then the report of both ledgers as one PDF.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs" / "study-design.md"

pytestmark = pytest.mark.slow


def _page() -> tuple[str, list[list[str]]]:
    text = DOCS.read_text(encoding="utf-8").split("## A whole study from this page", 1)[1]
    toml = re.search(r"```toml\n(.*?)```", text, re.S)
    commands = re.search(r"```\n(speechbandit schedule.*?)```", text, re.S)
    assert toml is not None and commands is not None
    lines = [shlex.split(line) for line in commands.group(1).strip().splitlines()]
    return toml.group(1), lines


def _visitors(block: int) -> str:
    """Six visitors with context; some rate well, some badly, some talk on."""
    out = []
    for i in range(6):
        crowd = "yes" if (i + block) % 2 else "no"
        group = "single" if i % 3 else "group"
        out.append(f"/visitor crowd={crowd} group={group}")
        out.append("Where are the toilets?")
        if i % 2 == 0:
            out.append("And the pharmacy?")
        out.append("Thank you!")
        out.append("")
        out.append(f"/rate {7 if i % 3 else 3}")
    return "\n".join(out) + "\n"


def test_a_whole_study_runs_from_the_docs(tmp_path: Path) -> None:
    pytest.importorskip("statsmodels")
    pytest.importorskip("matplotlib")
    config, commands = _page()
    (tmp_path / "robot.toml").write_text(config, encoding="utf-8")
    env = {**os.environ, "PYTHONWARNINGS": "error"}
    for argv in commands:
        assert argv[0] == "speechbandit"
        if "<" in argv:  # "< visitors.txt": the scripted visitors come on stdin
            argv = argv[: argv.index("<")]
        block = int(argv[argv.index("--block") + 1]) if "--block" in argv else 0
        done = subprocess.run(
            [sys.executable, "-m", "speechbandit.cli", *argv[1:]],
            cwd=tmp_path,
            input=_visitors(block) if argv[1] == "run" else "",
            capture_output=True,
            text=True,
            timeout=600,
            env=env,
        )
        assert done.returncode == 0, (argv, done.stdout[-2000:], done.stderr[-2000:])
        if argv[1] == "run":
            assert "condition " in done.stdout and "served 6 encounters" in done.stdout
    from speechbandit.ledger import interactions

    learnt = interactions(tmp_path / "kiosk-composite.db")
    uniform = interactions(tmp_path / "kiosk-uniform.db")
    assert len(learnt) == 12 and len(uniform) == 12  # two blocks of six visitors each
    assert {r["condition"] for r in learnt} == {"composite"}
    assert {r["condition"] for r in uniform} == {"uniform"}
    assert {r["composite"] for r in learnt} <= {0.0, 0.5, 1.0}
    assert any(r["composite"] == 0.5 for r in learnt + uniform)  # a graded value got through
    assert learnt[0]["crowd"] in ("yes", "no")  # the contextual policy's context is logged
    pdf = tmp_path / "results" / "report.pdf"
    assert pdf.read_bytes().startswith(b"%PDF")
    report = (tmp_path / "results" / "report.md").read_text(encoding="utf-8")
    assert "Conditions compared (block and weekday as covariates)" in report
    assert "composite is graded" in report
