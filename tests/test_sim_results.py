"""Simulation results: Table 2 layout, bands, summaries, files and figures."""

from __future__ import annotations

import csv
import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from speechbandit import Beta, InvalidArgumentError, MissingExtraError
from speechbandit.analysis.table2 import TABLE2_COLUMNS, Table2Row, table2_rows
from speechbandit.sim import (
    SimulationResult,
    paper_environment,
    plot_simulated_arm_share,
    plot_simulated_cumulative_reward,
    simulate,
)

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    """A small Thompson-sampling study of the paper's R_u rates."""
    return simulate("thompson", paper_environment("R_u"), rounds=90, replications=40, seed=5)


def test_counts_and_totals_agree_with_the_raw_arrays(result: SimulationResult) -> None:
    """counts, successes, cumulative sums and the headline means come from chosen/rewards."""
    assert result.counts.sum() == result.decisions == 40 * 120
    assert (result.successes <= result.counts).all()
    assert result.successes.sum() == result.rewards.sum()
    assert (result.cumulative_reward[:, -1] == result.rewards.sum(axis=1)).all()
    assert result.mean_cumulative_reward == pytest.approx(result.rewards.sum(axis=1).mean())
    assert result.mean_regret == pytest.approx(result.cumulative_regret[:, -1].mean())
    assert (np.diff(result.cumulative_regret, axis=1) >= -1e-12).all()
    assert sum(result.chosen_rate.values()) == pytest.approx(1.0)
    shares = result.arm_share()
    assert shares.shape == (120, 6) and np.allclose(shares.sum(axis=1), 1.0)


def test_table_has_the_papers_layout(result: SimulationResult) -> None:
    """Table2Row per arm: counts summed over replications, rates as fractions and percents."""
    table = result.table("R_u")
    assert all(isinstance(row, Table2Row) for row in table)
    assert [row.arm for row in table] == ["SC", "SD", "NC", "ND", "FC", "FD"]
    assert {row.condition for row in table} == {"R_u"}
    assert sum(row.pulls for row in table) == result.decisions
    for i, row in enumerate(table):
        assert row.total == result.decisions and row.replications == 40
        assert row.pulls == result.counts[:, i].sum()
        assert row.n == row.pulls  # every reward observed
        assert row.successes == result.successes[:, i].sum()
        assert row.pulls / row.replications == pytest.approx(result.counts[:, i].mean())
        assert row.success_rate == pytest.approx(row.successes / row.n)
        assert row.chosen_rate == pytest.approx(row.pulls / result.decisions)
        assert row.success_rate_pct == round(100 * row.successes / row.n, 1)
        # The cold start: 5 pulls per arm per replication, the first 30 rounds.
        assert row.cold_n == 5 * 40
        assert row.cold_successes == result.rewards[:, :30][result.chosen[:, :30] == i].sum()
    assert result.best_arm == "FC"


def test_table_counts_only_the_rewards_visitors_gave() -> None:
    """With missing rewards n counts the observed trials and successes only their rewards."""
    run = simulate(
        "uniform", paper_environment("R_u"), rounds=60, replications=30, seed=2, missing=0.5
    )
    for i, row in enumerate(run.table()):
        played = run.chosen == i
        assert row.pulls == played.sum()
        assert row.n == (played & run.observed).sum() < row.pulls
        assert row.successes == run.rewards[played & run.observed].sum()


def test_the_table_is_the_analysis_table(result: SimulationResult) -> None:
    """The simulator's rows are the analysis's Table2Row, built by table2_rows from its counts."""
    names = [arm.name for arm in result.arms]
    expected = table2_rows(
        "simulated",
        dict(zip(names, result.counts.sum(axis=0).tolist(), strict=True)),
        dict(zip(names, result.successes.sum(axis=0).tolist(), strict=True)),
        cold_n=dict.fromkeys(names, 200),
        cold_successes={
            name: int(result.rewards[:, :30][result.chosen[:, :30] == i].sum())
            for i, name in enumerate(names)
        },
        replications=40,
    )
    assert result.table() == expected


def test_bands_hold_mean_and_quantiles(result: SimulationResult) -> None:
    """bands() gives per-round means and quantiles of cumulative reward and regret."""
    bands = result.bands((0.05, 0.5, 0.95))
    assert bands["round"].tolist() == list(range(1, 121))
    np.testing.assert_allclose(bands["cumulative_reward_mean"], result.cumulative_reward.mean(0))
    np.testing.assert_allclose(
        bands["cumulative_regret_p50"], np.median(result.cumulative_regret, axis=0)
    )
    assert (bands["cumulative_reward_p5"] <= bands["cumulative_reward_p95"]).all()
    assert "cumulative_regret_p2_5" in result.bands((0.025,))
    for bad in ((1.5,), (float("nan"),), "0.5", (True,)):
        with pytest.raises(InvalidArgumentError, match="quantiles"):
            result.bands(bad)  # type: ignore[arg-type]


def test_posteriors_of_a_replication(result: SimulationResult) -> None:
    """posteriors(r) are Beta values from alpha/beta; bad indices and no-posterior runs fail."""
    posteriors = result.posteriors(3)
    assert list(posteriors.values())[0] == Beta(result.alpha[3, 0], result.beta[3, 0])  # type: ignore[index]
    for bad in (-1, 40, 1.0, True):
        with pytest.raises(InvalidArgumentError, match="replication"):
            result.posteriors(bad)  # type: ignore[arg-type]
    uniform = simulate("uniform", paper_environment("R_u"), rounds=5, replications=2, seed=1)
    with pytest.raises(InvalidArgumentError, match="no Beta posteriors"):
        uniform.posteriors(0)


def test_summary_is_json_ready_and_complete(result: SimulationResult) -> None:
    """summary() holds the CLI's keys and survives a JSON round trip."""
    summary = json.loads(json.dumps(result.summary()))
    for key in (
        "mean_cumulative_reward",
        "mean_regret",
        "chosen_rate",
        "best_arm",
        "most_chosen_arm",
        "decisions_per_second",
        "table",
    ):
        assert key in summary
    assert summary["seed"] == 5 and summary["total_rounds"] == 120
    assert summary["most_chosen_arm"] == result.most_chosen_arm


def test_save_writes_csv_and_json(result: SimulationResult, tmp_path: Path) -> None:
    """save() writes a Table 2 CSV, a per-round bands CSV and the JSON summary."""
    written = result.save(tmp_path / "out", figures=False)
    names = ["bands.csv", "bands.json", "summary.json", "table.csv"]
    assert sorted(p.name for p in written) == names
    bands_json = json.loads((tmp_path / "out" / "bands.json").read_text())
    assert bands_json["cumulative_reward_mean"] == pytest.approx(
        result.bands()["cumulative_reward_mean"].tolist()
    )
    table = list(csv.DictReader(io.StringIO((tmp_path / "out" / "table.csv").read_text())))
    assert list(table[0]) == list(TABLE2_COLUMNS)
    assert [row["arm"] for row in table] == ["SC", "SD", "NC", "ND", "FC", "FD"]
    assert int(table[4]["n"]) == result.table()[4].n
    bands = list(csv.reader(io.StringIO((tmp_path / "out" / "bands.csv").read_text())))
    assert len(bands) == 121 and bands[0][0] == "round"
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["best_arm"] == "FC"
    assert not list((tmp_path / "out").glob(".*"))  # no temporary files left behind
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    with pytest.raises(InvalidArgumentError, match="not a directory"):
        result.save(blocker)
    assert blocker.read_text() == "keep me"


def test_figures_are_png(result: SimulationResult, tmp_path: Path) -> None:
    """Both figures are written as PNG files (with the plot extra)."""
    pytest.importorskip("matplotlib")
    other = simulate("uniform", paper_environment("R_u"), rounds=90, replications=40, seed=5)
    reward = plot_simulated_cumulative_reward(
        {"thompson": result, "uniform": other}, tmp_path / "r.png"
    )
    share = plot_simulated_arm_share(result, tmp_path / "s.png")
    assert reward.read_bytes()[:8] == PNG and share.read_bytes()[:8] == PNG
    assert {p.name for p in result.save(tmp_path / "all")} >= {
        "cumulative_reward.png",
        "arm_share.png",
    }
    assert plot_simulated_cumulative_reward([result], tmp_path / "list.png").exists()
    with pytest.raises(InvalidArgumentError, match="band"):
        plot_simulated_cumulative_reward([result], tmp_path / "x.png", band=(0.9, 0.1))
    with pytest.raises(InvalidArgumentError, match="at least one"):
        plot_simulated_cumulative_reward({}, tmp_path / "x.png")
    with pytest.raises(InvalidArgumentError, match="SimulationResult"):
        plot_simulated_arm_share("result", tmp_path / "x.png")  # type: ignore[arg-type]


def test_figures_without_matplotlib_name_the_extra(
    result: SimulationResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Without matplotlib, plotting raises MissingExtraError naming the plot extra."""
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(MissingExtraError, match=r"pip install '\.\[plot\]'"):
        plot_simulated_arm_share(result, tmp_path / "s.png")
    assert not (tmp_path / "s.png").exists()
