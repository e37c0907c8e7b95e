"""Paper-ready figures (issue 25, item 7): one style for report, simulate and sweep."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("matplotlib")

from speechbandit.analysis import InteractionTable  # noqa: E402
from speechbandit.analysis import figures as report_figures  # noqa: E402
from speechbandit.cli import main  # noqa: E402
from speechbandit.sim import results as sim_results  # noqa: E402
from speechbandit.sim import sweep  # noqa: E402

LONG = (
    "fleet 'mall-east-wing-ground-floor' of 3 robots: cold-start 5 per arm, then thompson, "
    "forgetting 0.99"
)


def _captured(monkeypatch: pytest.MonkeyPatch, module: Any, name: str) -> list[Any]:
    figures: list[Any] = []
    original = getattr(module, name)

    def keep(figure: Any, *args: Any, **kwargs: Any) -> Any:
        figures.append(figure)
        return original(figure, *args, **kwargs)

    monkeypatch.setattr(module, name, keep)
    return figures


def _table() -> InteractionTable:
    rows = []
    for i in range(60):
        arm = ["SC", "ND", "FD"][i % 3]
        rows.append({"arm": arm, "phase": "bandit", "condition": "R_u", "R_u": int(i % 4 == 0)})
        rows.append({"arm": arm, "phase": "uniform", "condition": "uniform", "R_u": i % 2})
    return InteractionTable.from_rows(rows).with_policies({"R_u": LONG})


def test_report_figures_have_their_legend_outside_the_data_and_wrapped_titles(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    figures = _captured(monkeypatch, report_figures, "_save")
    table = _table()
    report_figures.plot_cumulative_reward(table, tmp_path / "c", format="png", dpi=50)
    report_figures.plot_arm_share(table, tmp_path / "a", format="png", dpi=50)
    for figure in figures:
        assert all(ax.get_legend() is None for ax in figure.axes)  # no legend over the data
        assert len(figure.legends) == 1
    cumulative, share = figures
    labels = [t.get_text() for t in cumulative.legends[0].get_texts()]
    assert "uniform sampling, 95 % band" in labels  # the baseline's confidence band
    assert cumulative.axes[0].collections  # drawn as a filled band
    title = share.axes[0].get_title()
    assert "\n" in title and max(len(line) for line in title.splitlines()) <= 42


def test_simulate_and_sweep_write_pdf_and_svg_at_a_chosen_dpi(tmp_path: Path) -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(["simulate", "--replications", "20", "--rounds", "30", "--out",
                       str(tmp_path / "sim"), "--format", "svg", "--dpi", "80"])  # fmt: skip
    assert status == 0
    assert (tmp_path / "sim" / "cumulative_reward.svg").read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "sim" / "arm_share.svg").exists()
    result = sweep(rounds=30, pulls_per_arm=1, replications=20, shares=[0.99], scheduler="serial")
    written = result.save_figures(tmp_path / "sweep", format="pdf")
    assert written and all(p.suffix == ".pdf" and p.read_bytes()[:4] == b"%PDF" for p in written)


def test_never_reached_is_written_as_such_and_labels_are_words(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    figures = _captured(monkeypatch, sim_results, "_save_figure")
    result = sweep(policy=["thompson", "uniform"], rounds=30, pulls_per_arm=1, replications=20,
                   shares=[0.99], scheduler="serial")  # fmt: skip
    result.save_figures(tmp_path, format="png", dpi=40)
    texts = {t.get_text().strip() for f in figures for ax in f.axes for t in ax.texts}
    assert "never reached" in texts
    ticks = [t.get_text() for f in figures for ax in f.axes for t in ax.get_yticklabels()]
    assert any(t.startswith("Thompson sampling") for t in ticks)
    assert not any("T=" in t or "n=" in t for t in ticks)  # readable, not raw design keys
    found = [f for f in figures if f.axes[0].get_title().startswith("P(best arm found)")][0]
    assert any(t.get_text() == "target share 0.99" for t in found.legends[0].get_texts())
