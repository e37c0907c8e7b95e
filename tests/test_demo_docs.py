"""docs/demo.md's sample output is executed, not pasted (issue 25, item 8)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs" / "demo.md"

pytestmark = pytest.mark.slow


def test_the_demo_page_shows_what_the_demo_prints(tmp_path: Path) -> None:
    text = DOCS.read_text(encoding="utf-8")
    block = re.search(r"<!-- demo-output -->\n```\n(.*?)```", text, re.S)
    assert block is not None
    done = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "demo", "--seed", "1", "--no-report",
         "--audio", "0"],
        cwd=tmp_path, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr

    def timeless(output: str) -> list[str]:
        return [re.sub(r" in [0-9.]+ s$", " in ... s", line) for line in output.splitlines()]

    assert timeless(done.stdout) == timeless(block.group(1))
