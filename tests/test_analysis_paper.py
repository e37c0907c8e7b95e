"""Done-when: ``speechbandit report`` reproduces the paper's Table 2 and Table A1 exactly."""

from __future__ import annotations

import csv
from pathlib import Path

from speechbandit.cli import main

from .analysis_logs import ARMS, paper_counts, paper_rows, write_csv


def _read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def test_report_reproduces_table2(tmp_path: Path) -> None:
    """descriptive.csv equals the paper's Table 2: n, successes, rates and chosen rates."""
    source = write_csv(paper_rows(), tmp_path / "paper.csv")
    out = tmp_path / "report"
    assert (
        main(["report", str(source), "--out", str(out), "--bootstrap", "50", "--format", "svg"])
        == 0
    )
    rows = _read(out / "descriptive.csv")
    assert list(rows[0]) == [
        "condition", "arm", "cold_n", "cold_successes", "n", "successes", "success_rate_pct",
        "chosen_rate_pct", "mean_reward",
    ]  # fmt: skip
    paper = paper_counts()["thompson"]
    expected = []
    for condition in ("R_u", "R_c", "R_t"):
        for arm in ARMS:
            table = paper[condition]
            expected.append(
                {
                    "condition": condition,
                    "arm": arm,
                    "cold_n": str(table["cold_start"][arm][0]),
                    "cold_successes": str(table["cold_start"][arm][1]),
                    "n": str(table["all"][arm][0]),
                    "successes": str(table["all"][arm][1]),
                    "success_rate_pct": f"{table['succ_rate_pct'][arm]:.1f}",
                    "chosen_rate_pct": f"{table['chosen_rate_pct'][arm]:.1f}",
                    "mean_reward": f"{table['all'][arm][1] / table['all'][arm][0]:.4f}",
                }
            )
    assert rows == expected
    markdown = (out / "descriptive.md").read_text(encoding="utf-8")
    assert "| ND | 5 | 4 | 240 | 146 | 60.8 | 50.0 |" in markdown
    latex = (out / "descriptive.tex").read_text(encoding="utf-8")
    assert r"\toprule" in latex and r"\midrule" in latex and r"\bottomrule" in latex
    assert r"ND & 5 & 4 & 240 & 146 & 60.8 & 50.0 \\" in latex
    report = (out / "report.md").read_text(encoding="utf-8")
    assert "| ND | 5 | 4 | 240 | 146 | 60.8 | 50.0 |" in report


def test_report_reproduces_table_a1(tmp_path: Path) -> None:
    """descriptive_uniform.csv equals Appendix Table A1 (Thompson beside uniform sampling)."""
    source = write_csv(paper_rows(), tmp_path / "paper.csv")
    out = tmp_path / "report"
    assert (
        main(["report", str(source), "--out", str(out), "--bootstrap", "50", "--format", "svg"])
        == 0
    )
    rows = _read(out / "descriptive_uniform.csv")
    paper = paper_counts()
    got = {(r["reward"], r["arm"]): r for r in rows}
    assert len(got) == 18
    for signal in ("R_u", "R_c", "R_t"):
        for arm in ARMS:
            row = got[(signal, arm)]
            ts = paper["thompson"][signal]
            uniform = paper["uniform"][signal]
            assert (int(row["ts_n"]), int(row["ts_succ"])) == tuple(ts["all"][arm])
            assert row["ts_succ_rate_pct"] == f"{ts['succ_rate_pct'][arm]:.1f}"
            assert (int(row["uniform_n"]), int(row["uniform_succ"])) == tuple(
                uniform["counts"][arm]
            )
            assert row["uniform_succ_rate_pct"] == f"{uniform['succ_rate_pct'][arm]:.1f}"
