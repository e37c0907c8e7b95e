"""docs/adapters-sota.md runs as written and prints what it shows."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

pytest.importorskip("serial")

DOCS = Path(__file__).resolve().parents[1] / "docs" / "adapters-sota.md"


def test_adapter_page_examples_run_and_print_what_they_show() -> None:
    """Every python block runs in order; each one followed by a text block prints exactly it."""
    text = DOCS.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```(?:\n\n```text\n(.*?)```)?", text, re.S)
    assert len(blocks) >= 4
    namespace: dict[str, object] = {}
    try:
        for code, expected in blocks:
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                exec(compile(code, str(DOCS), "exec"), namespace)
            if expected:
                assert out.getvalue() == expected
    finally:
        for name in ("sota", "robot"):
            closer = getattr(namespace.get(name), "close", None)
            if closer is not None:
                closer()
