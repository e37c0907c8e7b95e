"""Observers vs transcript (Cohen's kappa) and what each rating threshold would have learnt."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.analysis import (
    InteractionTable,
    rating_thresholds,
    read_interactions,
    transcript_agreement,
    write_report,
)
from speechbandit.errors import InvalidArgumentError

# Each arm's distribution over the ratings 1..7: SC is steady (mostly 5s), FD polarising
# (1s and 7s); which arm is best depends on the threshold.
RATINGS = {
    "SC": [0.0, 0.0, 0.05, 0.15, 0.7, 0.05, 0.05],
    "FD": [0.35, 0.05, 0.05, 0.05, 0.05, 0.05, 0.4],
}


def _kappa(a: list[int], b: list[int]) -> float:
    x, y = np.array(a), np.array(b)
    observed = np.mean(x == y)
    chance = np.mean(x) * np.mean(y) + np.mean(1 - x) * np.mean(1 - y)
    return float((observed - chance) / (1 - chance))


def test_observers_and_transcript_agreement_from_a_ledger(tmp_path: Path) -> None:
    """R_c from the observers, R_c_transcript beside it: kappa as the textbook formula."""
    pytest.importorskip("statsmodels")
    rng = np.random.default_rng(1)
    path = tmp_path / "observed.jsonl"
    votes, transcript = [], []
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1), learn_from="R_c") as learner:
        for _ in range(40):
            decision = learner.decide()
            truth = int(rng.random() < 0.5)
            seen = truth if rng.random() < 0.85 else 1 - truth
            learner.reward(decision.id, float(truth), signal="R_c", source="observers")
            learner.reward(decision.id, float(seen), signal="R_c_transcript", source="transcript")
            votes.append(truth)
            transcript.append(seen)
    table = read_interactions(path)
    (result,) = transcript_agreement(table)
    assert (result.signal, result.other, result.n_items) == ("R_c", "R_c_transcript", 40)
    assert result.observed == pytest.approx(np.mean(np.array(votes) == np.array(transcript)))
    assert result.kappa is not None
    assert result.kappa.kappa == pytest.approx(_kappa(votes, transcript), abs=1e-12)
    write_report(table, tmp_path / "report", n_bootstrap=20, format="svg")
    markdown = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "## Observers' majority vote and the transcript" in markdown
    assert "| R_c | R_c_transcript | 40 | " in markdown
    # The transcript's column is a reward signal, not context, and nothing to learn from.
    assert "R_c_transcript" not in table.context_columns and table.learnt_conditions == ("R_c",)


def test_agreement_is_undefined_when_one_value_throughout() -> None:
    """Both sources always 1: agreement 100 %, kappa undefined (None), not an error."""
    rows = [
        {"arm": "SC", "phase": "bandit", "condition": "R_t", "R_t": 1, "R_t_transcript": 1}
        for _ in range(4)
    ]
    (result,) = transcript_agreement(InteractionTable.from_rows(rows))
    assert result.observed == 1.0 and result.kappa is None


def _rated_rows(n: int, seed: int) -> list[dict[str, object]]:
    """A uniform log of the two arms with 1-7 ratings (propensity 1/2 logged)."""
    rng = np.random.default_rng(seed)
    rows: list[dict[str, object]] = []
    for _ in range(n):
        arm = str(rng.choice(list(RATINGS)))
        rating = int(rng.choice(np.arange(1, 8), p=RATINGS[arm]))
        rows.append(
            {
                "arm": arm,
                "phase": "uniform",
                "condition": "uniform",
                "R_u": int(rating >= 6),
                "rating": rating,
                "propensity": 0.5,
            }
        )
    return rows


def test_each_threshold_off_policy_from_one_log(tmp_path: Path) -> None:
    """SNIPS of 1[rating >= k] per arm recovers the planted truth; the favoured arm flips."""
    table = InteractionTable.from_rows(_rated_rows(1200, seed=2))
    rows = rating_thresholds(table, n_bootstrap=200, seed=3)
    assert [r.threshold for r in rows] == [2, 3, 4, 5, 6, 7]
    for row in rows:
        for arm, probs in RATINGS.items():
            truth = sum(probs[row.threshold - 1 :])
            assert abs(row.values[arm].value - truth) < 0.07, (row.threshold, arm)
            assert row.values[arm].lower <= row.values[arm].value <= row.values[arm].upper
    by_k = {r.threshold: r for r in rows}
    assert by_k[2].favoured == "SC" and by_k[5].favoured == "SC"  # steady fives win low bars
    assert by_k[6].favoured == "FD" and by_k[7].favoured == "FD"  # sevens win high ones
    assert by_k[5].favoured_paper_value == pytest.approx(by_k[6].values["SC"].value)
    write_report(table, tmp_path / "report", n_bootstrap=20, format="svg")
    markdown = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "## What each rating threshold would have learnt" in markdown
    assert "| >= 6 |" in markdown and "| >= 2 |" in markdown
    with pytest.raises(InvalidArgumentError, match="thresholds"):
        rating_thresholds(table, thresholds=[8])
    unrated = InteractionTable.from_rows([{"arm": "SC", "phase": "bandit", "condition": "R_u"}])
    with pytest.raises(InvalidArgumentError, match="no rated interactions"):
        rating_thresholds(unrated)
