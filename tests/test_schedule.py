"""A counterbalanced study schedule (issue 25, item 11): balance, the CLI, and run --schedule."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
from collections import Counter
from datetime import date, datetime
from pathlib import Path

import pytest

from speechbandit.cli import main
from speechbandit.errors import InvalidArgumentError
from speechbandit.ledger import interactions
from speechbandit.robot.listener import EndOfInput, Utterance
from speechbandit.schedule import BlockListener, condition_store, make_schedule, read_schedule

DOCS = Path(__file__).resolve().parent.parent / "docs" / "robot.md"
CONDITIONS = ["R_u", "R_c", "R_t", "uniform"]


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize(("days", "blocks"), [(14, 2), (10, 3), (5, 1), (31, 2), (3, 5)])
def test_every_condition_gets_as_many_blocks_and_weekend_blocks_within_one(
    seed: int, days: int, blocks: int
) -> None:
    plan = make_schedule(CONDITIONS, start=date(2026, 3, 2 + seed % 7), days=days, blocks=blocks,
                         seed=seed)  # fmt: skip
    assert len(plan.blocks) == days * blocks
    for weekend in (None, True, False):
        counts = plan.counts(weekend=weekend)
        values = [counts.get(c, 0) for c in CONDITIONS]
        assert max(values) - min(values) <= 1, (weekend, counts)


def test_the_schedule_is_random_within_the_constraints_and_seeded() -> None:
    first = make_schedule(CONDITIONS, start=date(2026, 3, 2), days=14, blocks=2, seed=1)
    again = make_schedule(CONDITIONS, start=date(2026, 3, 2), days=14, blocks=2, seed=1)
    other = make_schedule(CONDITIONS, start=date(2026, 3, 2), days=14, blocks=2, seed=2)
    order = [b.condition for b in first.blocks]
    assert order == [b.condition for b in again.blocks]
    assert order != [b.condition for b in other.blocks]
    # Not one fixed rotation: the first four-block runs are different permutations.
    runs = {tuple(order[i : i + 4]) for i in range(0, 16, 4)}
    assert len(runs) > 1


def test_the_cli_writes_the_schedule_and_read_schedule_reads_it(tmp_path: Path) -> None:
    out = tmp_path / "schedule.csv"
    args = ["schedule", "--conditions", "R_u,R_c,R_t,uniform", "--start", "2026-03-02",
            "--days", "14", "--blocks", "2", "--seed", "5", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    with open(out, newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0])[:3] == ["date", "block", "slot"] and "condition" in rows[0]
    assert len(rows) == 28
    weekend = Counter(r["condition"] for r in rows if r["weekend"] == "1")
    assert sorted(weekend.values()) == [2, 2, 2, 2]
    plan = read_schedule(out)
    assert plan.block(3).condition == rows[2]["condition"]
    moment = datetime(2026, 3, 2, 15, 30)
    assert plan.block_at(moment) == plan.block(2)
    assert plan.block_at(datetime(2026, 3, 2, 19, 0)) is None
    assert plan.next_block(datetime(2026, 3, 2, 19, 0)) == plan.block(3)


def test_bad_schedules_are_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(InvalidArgumentError, match="two or more different conditions"):
        make_schedule(["R_u", "R_u"], start=date(2026, 3, 2), days=2, seed=0)
    with pytest.raises(InvalidArgumentError, match="hours must look like"):
        make_schedule(["R_u", "uniform"], start=date(2026, 3, 2), days=2, seed=0, hours="10")
    bad = tmp_path / "bad.csv"
    bad.write_text("date,block,start,end\n2026-03-02,1,10:00,12:00\n", encoding="utf-8")
    with pytest.raises(InvalidArgumentError, match="lacks column.s. condition"):
        read_schedule(bad)


def test_a_block_listener_ends_at_the_blocks_end() -> None:
    class Lines:
        def __init__(self) -> None:
            self.given = 0

        def listen(self, timeout: float | None) -> object:
            self.given += 1
            return Utterance("hello")

        def close(self) -> None:
            pass

    now = [datetime(2026, 3, 2, 13, 59)]
    inner = Lines()
    listener = BlockListener(inner, datetime(2026, 3, 2, 14, 0), clock=lambda: now[0])
    assert listener.listen(1.0) == Utterance("hello")
    now[0] = datetime(2026, 3, 2, 14, 0)
    assert isinstance(listener.listen(1.0), EndOfInput) and not listener.exhausted
    assert inner.given == 1


def _config(tmp_path: Path) -> Path:
    found = re.search(r"```toml\n(.*?)```", DOCS.read_text("utf-8"), re.S)
    assert found is not None
    text = re.sub(r"\[robot\].*?\n\n", "", found.group(1), flags=re.S)
    text = text.replace('engine = "espeak"', 'engine = "none"')
    text = text.replace('output = "wav"', 'output = "none"')
    path = tmp_path / "robot.toml"
    path.write_text(text, "utf-8")
    return path


def test_run_with_a_schedule_gives_each_condition_its_ledger_and_signal(tmp_path: Path) -> None:
    config = _config(tmp_path)
    schedule = tmp_path / "schedule.csv"
    main(["schedule", "--conditions", "R_c,uniform", "--start", "2026-03-02", "--days", "1",
          "--blocks", "2", "--seed", "0", "--out", str(schedule)])  # fmt: skip
    plan = read_schedule(schedule)
    session = "Where are the toilets?\nThank you!\n\n/rate 6\n"
    for number in (1, 2):
        done = subprocess.run(
            [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config),
             "--schedule", str(schedule), "--block", str(number)],
            input=session, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert f"condition {plan.block(number).condition}" in done.stdout
    learnt = interactions(condition_store(tmp_path / "sota-mall.db", "R_c"))
    uniform = interactions(condition_store(tmp_path / "sota-mall.db", "uniform"))
    assert [r["condition"] for r in learnt] == ["R_c"] and learnt[0]["R_c"] == 1.0
    assert [r["condition"] for r in uniform] == ["uniform"] and uniform[0]["R_u"] == 1.0
    assert not (tmp_path / "sota-mall.db").exists()


def test_run_refuses_a_condition_the_config_cannot_score(tmp_path: Path) -> None:
    config = _config(tmp_path)
    schedule = tmp_path / "schedule.csv"
    make_schedule(["R_x", "uniform"], start=date(2026, 3, 2), days=1, seed=0).write_csv(schedule)
    done = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config),
         "--schedule", str(schedule), "--block", "1"],
        input="", capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 1
    assert "condition 'R_x' is no signal" in done.stderr
    assert not list(tmp_path.glob("*.db"))


@pytest.mark.slow
def test_the_report_compares_conditions_with_block_and_weekday_as_covariates(
    tmp_path: Path,
) -> None:
    pytest.importorskip("statsmodels")
    import numpy as np

    from speechbandit.analysis import InteractionTable, write_report

    plan = make_schedule(["R_c", "uniform"], start=date(2026, 3, 2), days=14, blocks=2, seed=4)
    rng = np.random.default_rng(0)
    rows = []
    for b in plan.blocks:
        begin = datetime.combine(b.date, b.start).timestamp()
        for i in range(6):
            arm = ["SC", "ND"][i % 2]
            p = 0.3 + 0.4 * b.weekend  # weekends are easier: the confound a schedule balances
            rows.append({"arm": arm, "phase": "uniform" if b.condition == "uniform" else "bandit",
                         "condition": b.condition, "timestamp": begin + 60 * i,
                         "propensity": 0.5, "R_c": int(rng.random() < p)})  # fmt: skip
    table = InteractionTable.from_rows(rows)
    write_report(table, tmp_path, n_bootstrap=20, format="png", schedule=plan)
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    section = text.split("## Conditions compared (block and weekday as covariates)")[1]
    assert "condition[T.R_c]" in section and "weekend[T.yes]" in section
    assert "| block |" in section.replace("block | ", "| block |") or " block " in section
    assert "Baseline condition: uniform." in section
