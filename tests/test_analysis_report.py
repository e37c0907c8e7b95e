"""The report: every file written, figures valid, HTML self-contained, CLI exit codes."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from speechbandit.analysis import InteractionTable, write_report
from speechbandit.errors import InvalidArgumentError

from .analysis_logs import simulated_rows, write_csv

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_full_report(tmp_path: Path) -> None:
    """A simulated deployment gives tables, PNG+SVG figures, GLMs, kappa and OPE in the report."""
    pytest.importorskip("matplotlib")
    pytest.importorskip("statsmodels")
    codes = tmp_path / "codes.csv"
    codes.write_text(
        "coder1,coder2\n" + "function,function\n" * 6 + "curiosity,education\n"
        "education,education\ncuriosity,curiosity\nfunction,curiosity\n"
    )
    table = InteractionTable.from_rows(simulated_rows(6, n_bandit=120, n_uniform=90))
    out = tmp_path / "out"
    report = write_report(
        table, out, codes=codes, n_bootstrap=200, seed=1, format=("png", "svg"), dpi=72
    )
    names = {path.name for path in report.files}
    for stem in ("posteriors", "cumulative_reward", "arm_share"):
        assert {f"{stem}.png", f"{stem}.svg"} <= names
        assert (out / f"{stem}.png").read_bytes()[:8] == PNG_MAGIC
        root = ElementTree.parse(out / f"{stem}.svg").getroot()
        assert root.tag.endswith("svg")
    expected = {"descriptive.csv", "descriptive.md", "descriptive.tex", "glm.csv"}
    assert expected | {"descriptive_uniform.csv", "report.md", "report.html"} <= names
    markdown = (out / "report.md").read_text(encoding="utf-8")
    for heading in (
        "## Caveats",
        "## Descriptive statistics (Table 2)",
        "## Posterior summaries",
        "## GLM: outcome on arm x context",
        "## Inter-coder agreement",
        "## Off-policy evaluation",
        "### Replay of Thompson sampling on the uniform log",
        "### Counterfactual reward design",
    ):
        assert heading in markdown
    assert "collected on other days" in markdown
    assert "![Posterior densities" in markdown and "(posteriors.png)" in markdown
    assert "Cohen's kappa = " in markdown
    assert "Null deviance = " in markdown and "AIC = " in markdown
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count('src="data:image/png;base64,') == 3
    assert "http://" not in page and "https://" not in page
    with open(out / "glm.csv", newline="") as handle:
        glm = list(csv.DictReader(handle))
    assert {row["condition"] for row in glm} == {"R_u", "R_c", "R_t"}
    assert {"", "separation", "singular"} >= {row["flag"] for row in glm}


def test_report_formula_follows_the_data(tmp_path: Path) -> None:
    """Without ask_direction and motivation the paper's terms for them are dropped, in one line."""
    pytest.importorskip("statsmodels")
    rows = [
        {k: v for k, v in row.items() if k not in ("ask_direction", "motivation")}
        for row in simulated_rows(7, n_bandit=30, n_uniform=0)
    ]
    write_report(InteractionTable.from_rows(rows), tmp_path, n_bootstrap=50, format="svg")
    markdown = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "Formula: outcome ~ arm + crowd + group + arm:crowd + arm:group." in markdown
    line = "The paper's model needs column(s) ask_direction, motivation, which this log lacks"
    assert markdown.count(line) == 3  # once per condition
    assert "fitted arm only" not in markdown and "NameError" not in markdown


def test_report_without_context_fits_arm_only(tmp_path: Path) -> None:
    """Without any context column the GLM section fits outcome ~ arm and says why."""
    pytest.importorskip("statsmodels")
    rows = [
        {k: v for k, v in row.items() if k not in ("crowd", "group", "ask_direction", "motivation")}
        for row in simulated_rows(7, n_bandit=30, n_uniform=0)
    ]
    write_report(InteractionTable.from_rows(rows), tmp_path, n_bootstrap=50, format="svg")
    markdown = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "Formula: outcome ~ arm." in markdown
    assert "needs column(s) crowd, group, ask_direction, motivation" in markdown


def test_a_formula_naming_a_missing_column_is_an_error(tmp_path: Path) -> None:
    """A formula the user gave that names a missing column fails naming it, writing nothing."""
    rows = [
        {k: v for k, v in row.items() if k != "motivation"}
        for row in simulated_rows(7, n_bandit=10, n_uniform=0)
    ]
    table = InteractionTable.from_rows(rows)
    with pytest.raises(InvalidArgumentError, match="names column.s. motivation that"):
        write_report(table, tmp_path / "out", formula="outcome ~ arm * motivation")
    assert not (tmp_path / "out").exists()
    pytest.importorskip("statsmodels")
    from speechbandit.analysis import fit_glm, fit_logit

    with pytest.raises(InvalidArgumentError, match="names column.s. motivation"):
        fit_glm(table, "R_u", formula="outcome ~ arm + motivation")
    with pytest.raises(InvalidArgumentError, match="names column.s. nonexistent"):
        fit_logit({"outcome": [0, 1], "arm": ["SC", "ND"]}, "outcome ~ nonexistent")


def test_report_rejects_empty_table(tmp_path: Path) -> None:
    """An empty table and a tiny bootstrap are errors, and nothing is written."""
    with pytest.raises(ValueError, match="empty"):
        write_report(InteractionTable([]), tmp_path / "x")
    table = InteractionTable.from_rows(simulated_rows(8, n_bandit=5, n_uniform=5))
    with pytest.raises(ValueError, match="n_bootstrap"):
        write_report(table, tmp_path / "y", n_bootstrap=3)
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONWARNINGS": "error"},
    )


def test_cli_report_subprocess(tmp_path: Path) -> None:
    """`speechbandit report` runs as a process; a bad row exits 1 naming row and column."""
    source = write_csv(simulated_rows(9, n_bandit=20, n_uniform=20), tmp_path / "log.csv")
    out = str(tmp_path / "out")
    done = _cli("report", str(source), "--out", out, "--bootstrap", "50", "--format", "svg")
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and (tmp_path / "out" / "report.html").is_file()
    lines = source.read_text().splitlines()
    lines[3] = lines[3].replace("bandit", "banditt", 1).replace("cold_start", "cold", 1)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    failed = _cli("report", str(bad), "--out", str(tmp_path / "bad"))
    assert failed.returncode == 1
    assert "row 3, column 'phase'" in failed.stderr


@pytest.mark.parametrize("seed", [2, 7])
def test_tiny_sparse_logs_still_give_a_report(tmp_path: Path, seed: int) -> None:
    """Few rows, arms a condition never tried, a custom signal: notes, never an exception."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(int(rng.integers(1, 12))):
        condition = str(rng.choice(["R_u", "liked", "uniform"]))
        phase = "uniform" if condition == "uniform" else str(rng.choice(["cold_start", "bandit"]))
        row: dict[str, object] = {
            "arm": str(rng.choice(["SC", "ND", "FD"])),
            "phase": phase,
            "condition": condition,
            "propensity": float(rng.choice([1 / 3, 0.5, 0.9])),
        }
        for signal in ("R_u", "liked"):
            if rng.random() < 0.7:
                row[signal] = int(rng.integers(0, 2))
        if rng.random() < 0.5:
            row["rating"] = int(rng.integers(1, 8))
        if rng.random() < 0.6:
            row["crowd"] = str(rng.choice(["no", "yes"]))
        rows.append(row)
    table = InteractionTable.from_rows(rows, signals=["liked"])
    report = write_report(table, tmp_path, n_bootstrap=10, format="svg", dpi=50)
    assert (tmp_path / "report.md").is_file() and report.directory == tmp_path
