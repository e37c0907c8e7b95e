"""Descriptive tables: rounding, unscored rows, and the Markdown/LaTeX/CSV renderings."""

from __future__ import annotations

from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit.analysis import (
    InteractionTable,
    comparison_csv,
    comparison_latex,
    comparison_markdown,
    descriptive_csv,
    descriptive_table,
    percent,
    uniform_comparison,
)

from .analysis_logs import paper_rows


@given(st.integers(1, 10_000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_percent_rounds_half_up_exactly(pair: tuple[int, int]) -> None:
    """percent(k, n) is 100 k / n rounded half up to one decimal, computed exactly."""
    part, whole = pair
    exact = (Decimal(100 * part) / Decimal(whole)).quantize(Decimal("0.1"), ROUND_HALF_UP)
    assert percent(part, whole) == float(exact)


def test_percent_validation() -> None:
    """percent rejects parts outside [0, whole]."""
    with pytest.raises(ValueError, match="part"):
        percent(3, 2)
    with pytest.raises(ValueError, match="part"):
        percent(-1, 2)


def test_unscored_rows_count_in_chosen_rate_only() -> None:
    """An unscored interaction counts towards the chosen rate, not towards n or successes."""
    rows = [
        {"arm": "SC", "phase": "cold_start", "condition": "R_t", "R_t": 1},
        {"arm": "SC", "phase": "bandit", "condition": "R_t", "R_t": None},
        {"arm": "FD", "phase": "bandit", "condition": "R_t", "R_t": 0},
        {"arm": "FD", "phase": "bandit", "condition": "R_t", "R_t": 0},
    ]
    sc, fd = descriptive_table(InteractionTable.from_rows(rows))
    assert (sc.cold_n, sc.cold_succ, sc.n, sc.succ, sc.succ_rate_pct) == (1, 1, 1, 1, 100.0)
    assert sc.chosen_rate_pct == 50.0 and fd.chosen_rate_pct == 50.0
    assert (fd.cold_n, fd.n, fd.succ_rate_pct) == (0, 2, 0.0)


def test_arm_without_scored_rows_has_empty_rate(tmp_path: Path) -> None:
    """An arm with no scored rows in a condition has an empty success rate in the CSV."""
    rows = [
        {"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 1},
        {"arm": "ND", "phase": "bandit", "condition": "R_c", "R_c": 1},
    ]
    table = descriptive_table(InteractionTable.from_rows(rows))
    descriptive_csv(table, tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert "R_u,ND,0,0,0,0,,0.0" in lines and "R_u,SC,0,0,1,1,100.0,100.0" in lines


def test_table_a1_renderings(tmp_path: Path) -> None:
    """Table A1 renders to CSV, Markdown and booktabs LaTeX with the paper's numbers."""
    rows = uniform_comparison(InteractionTable.from_rows(paper_rows()))
    comparison_csv(rows, tmp_path / "a1.csv")
    assert "R_c,FC,114,44,38.6,76,38,50.0" in (tmp_path / "a1.csv").read_text().splitlines()
    assert "| FD | 117 | 70 | 59.8 | 74 | 56 | 75.7 |" in comparison_markdown(rows)
    latex = comparison_latex(rows)
    assert r"FD & 117 & 70 & 59.8 & 74 & 56 & 75.7 \\" in latex
    assert latex.count(r"\toprule") == 3 and latex.count(r"\bottomrule") == 3
    assert r"\multicolumn{3}{c}{Thompson Sampling}" in latex
