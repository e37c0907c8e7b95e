"""docs/simulation.md: its examples run and print what they say."""

from __future__ import annotations

import doctest
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "simulation.md"


def test_simulation_docs_examples_run() -> None:
    """Every example in docs/simulation.md gives the output shown."""
    failures, tried = doctest.testfile(
        str(DOC), module_relative=False, optionflags=doctest.ELLIPSIS, verbose=False
    )
    assert tried > 10
    assert failures == 0
