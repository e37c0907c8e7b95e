"""Table 2 (one row type for the log and the simulator) and Table A1: units, renderings."""

from __future__ import annotations

import subprocess
import sys
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS
from speechbandit.analysis import (
    InteractionTable,
    Table2Row,
    comparison_csv,
    comparison_latex,
    comparison_markdown,
    percent,
    table2_csv,
    table2_from_log,
    table2_rows,
    uniform_comparison,
)
from speechbandit.errors import InvalidArgumentError

from .analysis_logs import ARMS, paper_counts, paper_rows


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
    sc, fd = table2_from_log(InteractionTable.from_rows(rows))
    assert (sc.cold_n, sc.cold_successes, sc.n, sc.successes) == (1, 1, 1, 1)
    assert sc.success_rate_pct == 100.0 and sc.success_rate == 1.0
    assert sc.chosen_rate_pct == 50.0 and fd.chosen_rate_pct == 50.0 and fd.chosen_rate == 0.5
    assert (fd.cold_n, fd.n, fd.success_rate_pct) == (0, 2, 0.0)


def test_arm_without_scored_rows_has_empty_rate(tmp_path: Path) -> None:
    """An arm with no scored rows in a condition has an empty success rate in the CSV."""
    rows = [
        {"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 1},
        {"arm": "ND", "phase": "bandit", "condition": "R_c", "R_c": 1},
    ]
    table = table2_from_log(InteractionTable.from_rows(rows))
    table2_csv(table, tmp_path / "t.csv")
    lines = (tmp_path / "t.csv").read_text().splitlines()
    assert "R_u,ND,0,0,0,0,,0.0," in lines and "R_u,SC,0,0,1,1,100.0,100.0,1.0000" in lines
    assert table[1].success_rate is None


def test_the_simulator_call_gives_the_log_rows_from_the_same_counts() -> None:
    """table2_rows from per-arm counts (numpy ints, Arm keys) equals table2_from_log of the log."""
    paper = paper_counts()["thompson"]["R_u"]
    from_log = [
        r for r in table2_from_log(InteractionTable.from_rows(paper_rows())) if r.condition == "R_u"
    ]
    arms = {arm.name: arm for arm in SPEECH_ARMS}
    from_counts = table2_rows(
        "R_u",
        pulls={arms[a]: np.int64(r.pulls) for a, r in zip(ARMS, from_log, strict=True)},
        successes={a: np.int64(paper["all"][a][1]) for a in ARMS},
        scored={a: paper["all"][a][0] for a in ARMS},
        cold_n={a: paper["cold_start"][a][0] for a in ARMS},
        cold_successes={a: paper["cold_start"][a][1] for a in ARMS},
    )
    assert from_counts == from_log
    assert all(type(r.n) is int and type(r.pulls) is int for r in from_counts)


def test_simulated_counts_over_replications() -> None:
    """Summed over replications the rates are exact fractions; means divide by replications."""
    rows = table2_rows("R_c", {"a": 300, "b": 100}, {"a": 150.0, "b": 10}, replications=4)
    a, b = rows
    assert (a.success_rate, a.chosen_rate, b.chosen_rate) == (0.5, 0.75, 0.25)
    assert a.pulls / a.replications == 75 and a.total == 400
    assert a.as_dict()["chosen_rate"] == 0.75 and a.as_dict()["replications"] == 4
    assert b.successes == 10 and type(a.successes) is int
    graded = table2_rows("R_u", {"a": 4}, {"a": 2.5})[0]
    assert graded.successes == 2.5 and graded.success_rate == 0.625


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pulls": {"a": 2}, "successes": {"a": 3}}, "successes 3 > n 2"),
        ({"pulls": {"a": 2}, "successes": {"b": 1}}, "'successes' names arms"),
        ({"pulls": {"a": -1}, "successes": {}}, "pulls"),
        ({"pulls": {"a": 2}, "successes": {}, "scored": {"a": 3}}, "n 3 > pulls 2"),
        ({"pulls": {"a": 2}, "successes": {}, "total": 1}, "pulls 2 > total 1"),
        ({"pulls": {"a": True}, "successes": {}}, "pulls"),
        ({"pulls": [2], "successes": {}}, "mapping keyed by arm name"),
        ({"pulls": {"a": 2}, "successes": {"a": float("nan")}}, "successes"),
    ],
)
def test_table2_rows_refuses_bad_counts(kwargs: dict[str, object], message: str) -> None:
    """Bad counts are a speechbandit error naming what is wrong."""
    with pytest.raises(InvalidArgumentError, match=message):
        table2_rows("R_u", **kwargs)  # type: ignore[arg-type]


def test_a_row_is_frozen_and_validated() -> None:
    """Table2Row is an immutable attrs value that checks its own counts."""
    row = Table2Row("R_u", "SC", n=1, successes=1, pulls=1, total=2)
    with pytest.raises(AttributeError):
        row.n = 2  # type: ignore[misc]
    with pytest.raises(InvalidArgumentError, match="cold_n 2 > n 1"):
        Table2Row("R_u", "SC", n=1, successes=1, pulls=1, total=2, cold_n=2)
    with pytest.raises(InvalidArgumentError, match="condition"):
        Table2Row("", "SC", n=1, successes=1, pulls=1, total=2)


def test_table2_imports_no_plotting_or_dataframes() -> None:
    """The simulator imports table2: it must not pull in pandas, statsmodels or matplotlib."""
    code = (
        "import sys; import speechbandit.analysis.table2 as m; "
        "m.table2_rows('R_u', {'a': 1}, {'a': 1}); "
        "print(sorted(k for k in ('pandas', 'statsmodels', 'matplotlib', "
        "'speechbandit.analysis.glm', 'speechbandit.analysis.report') if k in sys.modules))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60
    )
    assert done.stdout.strip() == "[]"


def test_old_names_warn_and_still_work() -> None:
    """descriptive_table, DescriptiveRow and analysis.table work one release, with a warning."""
    import speechbandit.analysis as analysis
    import speechbandit.analysis.table as old_table

    rows = [{"arm": "SC", "phase": "bandit", "condition": "R_u", "R_u": 1}]
    with pytest.warns(DeprecationWarning, match="table2_from_log"):
        describe = analysis.descriptive_table
    with pytest.warns(DeprecationWarning, match="Table2Row"):
        assert analysis.DescriptiveRow is Table2Row
    with pytest.warns(DeprecationWarning, match="interaction_table"):
        old = old_table.InteractionTable
    assert describe(old.from_rows(rows))[0].successes == 1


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
