"""Graded and composite rewards in the analysis (issue 25, item 1): every part takes [0, 1]."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.analysis import InteractionTable, fit_glm, read_interactions, write_report
from speechbandit.cli import main
from speechbandit.rewards import CompositeReward

pytest.importorskip("statsmodels")
pytest.importorskip("matplotlib")

RATES = {"SC": 0.3, "SD": 0.4, "NC": 0.6, "ND": 0.5, "FC": 0.2, "FD": 0.45}


def composite_ledger(path: Path, n: int = 80, seed: int = 3) -> Path:
    """A ledger learnt from ``mix`` = the mean of R_u and R_t (values 0, 0.5 and 1)."""
    rng = np.random.default_rng(seed)
    mix = CompositeReward({"R_u": 0.5, "R_t": 0.5}, signal="mix")
    policy = ThompsonSampling(list(SPEECH_ARMS), seed=seed)
    clock = iter(range(1_000_000, 2_000_000, 60))
    with Learner.open(path, policy, learn_from="mix", clock=lambda: float(next(clock))) as ledger:
        for i in range(n):
            crowd = "yes" if i % 3 == 0 else "no"
            decision = ledger.decide({"crowd": crowd})
            p = RATES[decision.arm.name]
            scores = {"R_u": float(rng.random() < p), "R_t": float(rng.random() < p + 0.2)}
            for signal, value in scores.items():
                ledger.reward(decision.id, value, signal=signal)
            ledger.reward(decision.id, mix.reward(scores))
    return path


def test_a_table_takes_fractions_and_refuses_values_outside_0_1() -> None:
    table = InteractionTable.from_rows(
        [{"arm": "SC", "phase": "bandit", "condition": "mix", "mix": "0.5"},
         {"arm": "ND", "phase": "bandit", "condition": "mix", "mix": 1}]
    )  # fmt: skip
    assert [r.rewards["mix"] for r in table] == [0.5, 1]
    assert not table.is_binary("mix")
    bad = [{"arm": "SC", "phase": "bandit", "condition": "mix", "mix": 1.5}]
    with pytest.raises(ValueError, match=r"row 1, column .mix.: reward must be a number in \[0, 1"):
        InteractionTable.from_rows(bad)


@pytest.mark.slow
def test_the_glm_of_a_graded_outcome_is_a_quasi_binomial_fit(tmp_path: Path) -> None:
    table = read_interactions(composite_ledger(tmp_path / "mix.db"))
    result = fit_glm(table, "mix")
    assert result.family.startswith("quasi-binomial")
    assert any("fractional" in note for note in result.notes)
    assert all(np.isfinite(t.beta) for t in result.terms if t.flag != "singular")
    assert all(t.flag != "separation" for t in result.terms)


@pytest.mark.slow
def test_report_of_a_ledger_learnt_from_a_composite_reward(tmp_path: Path) -> None:
    store = composite_ledger(tmp_path / "mix.db")
    out = tmp_path / "out"
    status = main(["report", str(store), "--out", str(out), "--bootstrap", "50", "--format", "png"])
    assert status == 0
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "mean reward" in text
    assert "quasi-binomial" in text
    assert (out / "cumulative_reward.png").exists() and (out / "posteriors.png").exists()
    header = (out / "descriptive.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "mean_reward" in header


@pytest.mark.slow
def test_binary_only_statistics_say_so_per_signal(tmp_path: Path) -> None:
    rows = [
        {"arm": a, "phase": "uniform", "condition": "uniform", "propensity": 1 / 6,
         "R_c": int(i % 2), "R_c_transcript": (i % 3) / 2, "crowd": "no"}
        for i, a in enumerate([arm.name for arm in SPEECH_ARMS] * 8)
    ]  # fmt: skip
    table = InteractionTable.from_rows(rows)
    report = write_report(table, tmp_path, n_bootstrap=20, format="png")
    assert any("R_c_transcript" in n and "0/1" in n for n in report.notes), report.notes
