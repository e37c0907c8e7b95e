"""Any signal name, several conditions side by side, figures for a paper (issue 15, analysis)."""

from __future__ import annotations

import csv
import struct
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling, Uniform
from speechbandit.analysis import InteractionTable, read_interactions, write_report
from speechbandit.cli import main
from speechbandit.errors import InvalidArgumentError

RATES = {"SC": 0.3, "SD": 0.2, "NC": 0.5, "ND": 0.7, "FC": 0.4, "FD": 0.35}


def _ledger(path: Path, signal: str, *, visitors: int, seed: int, uniform: bool = False) -> Path:
    """A real ledger: a policy learning from ``signal`` on a seeded visitor population."""
    rng = np.random.default_rng(seed)
    if uniform:
        policy = Uniform(SPEECH_ARMS, seed=seed)
        learn_from = signal
    else:
        policy = ColdStart(
            ThompsonSampling(SPEECH_ARMS, forgetting=0.9, seed=seed), pulls_per_arm=2
        )
        learn_from = signal
    with Learner.open(path, policy, learn_from=learn_from) as learner:
        for _ in range(visitors):
            crowd = str(rng.choice(["no", "yes"]))
            decision = learner.decide(
                {"crowd": crowd, "group": str(rng.choice(["group", "single"]))}
            )
            success = float(rng.random() < RATES[decision.arm.name])
            learner.reward(decision.id, success, signal=signal)
    return path


def _png_size(path: Path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def _svg_text(path: Path) -> str:
    root = ElementTree.parse(path).getroot()
    return " ".join(t for t in root.itertext() if t.strip())


def test_a_ledger_learnt_from_any_signal_name_is_reported(tmp_path: Path) -> None:
    """`speechbandit report` reads a ledger learnt from "liked": Table 2, figures and GLM."""
    pytest.importorskip("matplotlib")
    store = _ledger(tmp_path / "liked.jsonl", "liked", visitors=60, seed=1)
    out = tmp_path / "report"
    assert (
        main(["report", str(store), "--out", str(out), "--bootstrap", "20", "--format", "svg"]) == 0
    )
    with open(out / "descriptive.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert {r["condition"] for r in rows} == {"liked"}
    assert sum(int(r["n"]) for r in rows) == 60
    markdown = (out / "report.md").read_text(encoding="utf-8")
    assert "### liked" in markdown
    title = _svg_text(out / "posteriors.svg")
    assert "learnt from liked" in title and "forgetting 0.9" in title
    assert "after 2 cold-start pulls per arm" in title


def test_several_ledgers_are_drawn_side_by_side(tmp_path: Path) -> None:
    """Three ledgers (two learnt signals and uniform): a panel, a Table 2, a share per condition."""
    pytest.importorskip("matplotlib")
    stores = [
        _ledger(tmp_path / "ru.db", "R_u", visitors=50, seed=2),
        _ledger(tmp_path / "liked.jsonl", "liked", visitors=40, seed=3),
        _ledger(tmp_path / "uniform.jsonl", "R_u", visitors=30, seed=4, uniform=True),
    ]
    table = read_interactions(stores)
    assert table.conditions == ("R_u", "liked", "uniform")
    assert table.policies["uniform"] == "uniform sampling"
    out = tmp_path / "report"
    args = ["report", *map(str, stores), "--out", str(out), "--bootstrap", "20"]
    assert main([*args, "--format", "png,svg", "--dpi", "150"]) == 0
    with open(out / "descriptive.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["condition"] for r in rows] == ["R_u"] * 6 + ["liked"] * 6
    markdown = (out / "report.md").read_text(encoding="utf-8")
    assert "## Arm shares per condition" in markdown
    assert "| Arm | R_u | liked | uniform |" in markdown
    # Fig. 4: one panel per learnt condition, each titled with its condition and policy.
    text = _svg_text(out / "posteriors.svg")
    assert "learnt from R_u (user rating)" in text and "learnt from liked" in text
    width, _ = _png_size(out / "posteriors.png")
    assert width == pytest.approx(2 * 4.4 * 150, abs=2)
    assert not (out / "posteriors.pdf").exists()
    shares = _svg_text(out / "arm_share.svg")
    assert "uniform sampling" in shares and "learnt from liked" in shares
    # The uniform log is scored under R_u: the cumulative-reward panel draws it as logged.
    assert "uniform sampling (logged)" in _svg_text(out / "cumulative_reward.svg")


def test_figures_at_300_dpi_in_three_formats_and_the_promised_baseline(tmp_path: Path) -> None:
    """Default figures: 300 dpi PNG, PDF and SVG; no uniform log: its expected line is drawn."""
    pytest.importorskip("matplotlib")
    from speechbandit.analysis.figures import plot_cumulative_reward, plot_posteriors

    table = read_interactions(_ledger(tmp_path / "ru.jsonl", "R_u", visitors=40, seed=5))
    paths = plot_posteriors(table, tmp_path / "fig4")
    assert [p.suffix for p in paths] == [".png", ".pdf", ".svg"]
    assert _png_size(paths[0])[0] == pytest.approx(4.4 * 300, abs=2)
    assert paths[1].read_bytes()[:5] == b"%PDF-"
    again = plot_posteriors(table, tmp_path / "again")
    assert again[1].read_bytes() == paths[1].read_bytes()  # no creation date: same bytes
    cumulative = plot_cumulative_reward(table, tmp_path / "cum", format="svg")
    text = _svg_text(cumulative[0])
    assert "uniform sampling (expected" in text and "forgetting 0.9" in text
    with pytest.raises(InvalidArgumentError, match="format"):
        plot_posteriors(table, tmp_path / "x", format="jpg")
    with pytest.raises(InvalidArgumentError, match="dpi"):
        plot_posteriors(table, tmp_path / "x", dpi=0)
    with pytest.raises(InvalidArgumentError, match="format"):
        write_report(table, tmp_path / "bad", format=["png", "gif"])
    assert not (tmp_path / "bad").exists() and not list(tmp_path.glob("x.*"))


def test_the_same_log_twice_is_refused(tmp_path: Path) -> None:
    """Reading one ledger twice is an error naming the repeated decision id."""
    store = _ledger(tmp_path / "a.jsonl", "R_c", visitors=5, seed=6)
    with pytest.raises(InvalidArgumentError, match="the same log given twice"):
        read_interactions([store, store])
    with pytest.raises(InvalidArgumentError, match="no input"):
        read_interactions([])
    both = InteractionTable.concat(
        [
            InteractionTable.from_rows(
                [{"arm": "SC", "phase": "bandit", "condition": "a", "a": 1}]
            ),
            InteractionTable.from_rows(
                [{"arm": "ND", "phase": "bandit", "condition": "b", "b": 0}]
            ),
        ]
    )
    assert both.signals == ("a", "b") and both[0].rewards == {"a": 1, "b": None}
    with pytest.raises(InvalidArgumentError, match="list of names"):
        InteractionTable.from_rows([], signals="liked")  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="cannot name a reward signal"):
        InteractionTable.from_rows([], signals=["arm"])


def test_one_ledger_that_learnt_from_several_signals(tmp_path: Path) -> None:
    """A ledger whose learner switched learn_from is one condition per signal, side by side."""
    pytest.importorskip("matplotlib")
    path = tmp_path / "switched.jsonl"
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1), learn_from="R_u") as learner:
        for _ in range(12):
            learner.reward(learner.decide().id, 1.0, signal="R_u")
    with Learner.open(path, learn_from="R_t") as learner:
        for _ in range(8):
            learner.reward(learner.decide().id, 0.0, signal="R_t")
    table = read_interactions(path)
    assert table.learnt_conditions == ("R_u", "R_t")
    assert [len(table.select(condition=c)) for c in table.conditions] == [12, 8]
    write_report(table, tmp_path / "report", n_bootstrap=20, format="svg")
    text = _svg_text(tmp_path / "report" / "posteriors.svg")
    assert "learnt from R_u (user rating)" in text and "learnt from R_t (>= 2 turns)" in text
