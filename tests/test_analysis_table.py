"""The interaction table reader: valid rows parse, every bad row names its row and column."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit.analysis import InteractionTable, read_interactions
from speechbandit.errors import InvalidDataError

from .analysis_logs import simulated_rows, write_csv
from .strategies import interaction_rows

HEADER = "arm,phase,condition,R_u,R_c,R_t,rating,timestamp,propensity,decision_id,crowd\n"
GOOD = "SC,bandit,R_u,1,,,6,2026-01-05T10:00:00Z,0.25,a,no\n"


def _csv(tmp_path: Path, *lines: str, header: str = HEADER) -> Path:
    path = tmp_path / "table.csv"
    path.write_text(header + "".join(lines), encoding="utf-8")
    return path


def test_reads_every_column(tmp_path: Path) -> None:
    """A good CSV row parses into typed values; extra columns become context."""
    table = read_interactions(_csv(tmp_path, GOOD, "ND,uniform,uniform,0,1,1,,1767607300,,b,\n"))
    first, second = table
    assert (first.arm, first.phase, first.condition) == ("SC", "bandit", "R_u")
    assert first.rewards == {"R_u": 1, "R_c": None, "R_t": None}
    assert first.rating == 6 and first.propensity == 0.25 and first.decision_id == "a"
    assert first.timestamp == 1767607200.0
    assert first.context == {"crowd": "no"} and second.context == {"crowd": None}
    assert second.rewards == {"R_u": 0, "R_c": 1, "R_t": 1}
    assert table.context_columns == ("crowd",)
    assert table.conditions == ("R_u", "uniform")


def test_rows_sorted_by_timestamp_when_all_have_one() -> None:
    """Rows are put in time order when every row has a timestamp, kept as given otherwise."""
    rows = [
        {"arm": "ND", "phase": "bandit", "condition": "R_c", "timestamp": 20},
        {"arm": "SC", "phase": "bandit", "condition": "R_c", "timestamp": 10},
    ]
    assert [r.arm for r in InteractionTable.from_rows(rows)] == ["SC", "ND"]
    rows[0]["timestamp"] = None
    assert [r.arm for r in InteractionTable.from_rows(rows)] == ["ND", "SC"]


@pytest.mark.parametrize(
    ("line", "column"),
    [
        ("SC,bandit,R_u,2,,,,,,,\n", "R_u"),
        ("SC,bandit,R_u,1,yes,,,,,,\n", "R_c"),
        ("SC,bandit,R_u,1,,,8,,,,\n", "rating"),
        ("SC,bandit,R_u,1,,,6.5,,,,\n", "rating"),
        ("SC,bandit,R_u,1,,,,yesterday,,,\n", "timestamp"),
        ("SC,bandit,R_u,1,,,,,0,,\n", "propensity"),
        ("SC,bandit,R_u,1,,,,,nan,,\n", "propensity"),
        ("SC,bandit,R_u,1,,,,,1.5,,\n", "propensity"),
        (",bandit,R_u,1,,,,,,,\n", "arm"),
        ("SC,warmup,R_u,1,,,,,,,\n", "phase"),
        ("SC,bandit,arm,1,,,,,,,\n", "condition"),
        ("SC,bandit,,1,,,,,,,\n", "condition"),
        ("SC,uniform,R_u,1,,,,,,,\n", "phase"),
        ("SC,bandit,uniform,1,,,,,,,\n", "phase"),
        ("SC,bandit,R_u,1,,,,,,a,\n", "decision_id"),
    ],
)
def test_bad_row_names_row_and_column(tmp_path: Path, line: str, column: str) -> None:
    """A bad value raises InvalidDataError naming the data row (2 here) and the column."""
    with pytest.raises(InvalidDataError, match=rf"^row 2, column '{column}'"):
        read_interactions(_csv(tmp_path, GOOD, line))


def test_malformed_files(tmp_path: Path) -> None:
    """Missing files, headers without required columns, ragged rows and unknown kinds fail."""
    with pytest.raises(InvalidDataError, match="no such file"):
        read_interactions(tmp_path / "absent.csv")
    with pytest.raises(InvalidDataError, match="lacks the column"):
        read_interactions(_csv(tmp_path, "SC,1\n", header="arm,R_u\n"))
    with pytest.raises(InvalidDataError, match="row 1: more values"):
        read_interactions(_csv(tmp_path, "SC,bandit,R_u,1,,,,,,,,,extra\n"))
    with pytest.raises(InvalidDataError, match="empty"):
        read_interactions(_csv(tmp_path, header=""))
    with pytest.raises(InvalidDataError, match="repeats"):
        read_interactions(_csv(tmp_path, header="arm,phase,condition,arm\n"))
    other = tmp_path / "table.parquet"
    other.write_bytes(b"PAR1")
    with pytest.raises(InvalidDataError, match=r"expected a \.csv"):
        read_interactions(other)


def test_select_and_validation() -> None:
    """select filters by condition and phase; an absent condition has no rows, a bad phase errs."""
    table = InteractionTable.from_rows(simulated_rows(0, n_bandit=10, n_uniform=12))
    assert len(table.select(condition="uniform")) == 12
    assert len(table.select(condition="R_u", phase="cold_start")) == 30
    assert len(table.select(phase=["cold_start", "bandit"])) == 3 * 40
    assert len(table.select(condition="R_z")) == 0
    with pytest.raises(ValueError, match="condition"):
        table.select(condition="")
    with pytest.raises(ValueError, match="unknown phase"):
        table.select(phase="warmup")


def test_csv_round_trip(tmp_path: Path) -> None:
    """A simulated log written as CSV reads back into the same interactions."""
    rows = simulated_rows(2, n_bandit=20, n_uniform=20)
    direct = InteractionTable.from_rows(rows)
    via_csv = read_interactions(write_csv(rows, tmp_path / "log.csv"))
    assert list(via_csv) == list(direct)


def test_ledger_store(tmp_path: Path) -> None:
    """A real ledger store (.jsonl / .db) reads as the interactions the learner logged."""
    from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling

    for suffix in (".jsonl", ".db"):
        path = tmp_path / f"log{suffix}"
        policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=1, seed=2)
        logged = []
        with Learner.open(path, policy, learn_from="R_u") as learner:
            for i in range(9):
                context = {"crowd": "yes" if i % 2 else "no", "group": "single"}
                decision = learner.decide(context)
                learner.reward(decision.id, float(i % 3 == 0))
                learner.reward(decision.id, float(i % 2), signal="R_c")
                logged.append((decision.arm.name, decision.cold_start, float(i % 3 == 0)))
        table = read_interactions(path)
        assert [(r.arm, r.phase, r.condition) for r in table] == [
            (arm, "cold_start" if cold else "bandit", "R_u") for arm, cold, _ in logged
        ]
        assert [r.rewards["R_u"] for r in table] == [reward for _, _, reward in logged]
        assert [r.context["crowd"] for r in table] == ["no", "yes"] * 4 + ["no"]


@settings(max_examples=50)
@given(st.lists(interaction_rows(), max_size=12))
def test_csv_round_trip_property(rows: list[dict[str, object]]) -> None:
    """Any valid rows written as CSV read back as the same interactions."""
    import tempfile

    with tempfile.TemporaryDirectory() as directory:
        path = write_csv(rows, Path(directory) / "rows.csv") if rows else None
        if path is None:
            return
        assert list(read_interactions(path)) == list(InteractionTable.from_rows(rows))


def test_store_paths_go_through_the_ledger(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """.db and .jsonl paths are read with speechbandit.ledger.interactions, rows validated."""
    rows = simulated_rows(5, n_bandit=3, n_uniform=3)
    calls: list[Path] = []

    def interactions(path: Path) -> list[dict[str, object]]:
        calls.append(Path(path))
        return rows

    ledger = types.ModuleType("speechbandit.ledger")
    ledger.interactions = interactions  # type: ignore[attr-defined]
    ledger.STORE_SUFFIXES = (".db", ".sqlite", ".sqlite3", ".jsonl")  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "speechbandit.ledger", ledger)
    monkeypatch.setattr("speechbandit.analysis.interaction_table.store_policies", lambda path: {})
    for name in ("log.db", "log.jsonl"):
        (tmp_path / name).write_bytes(b"")
        table = read_interactions(tmp_path / name)
        assert list(table) == list(InteractionTable.from_rows(rows))
    assert calls == [tmp_path / "log.db", tmp_path / "log.jsonl"]
    rows = [{**rows[0], "R_u": 7}]
    with pytest.raises(InvalidDataError, match="row 1, column 'R_u'"):
        read_interactions(tmp_path / "log.db")


def test_short_rows_and_ledger_columns(tmp_path: Path) -> None:
    """A row that ends early names its row and column; robot_id and expired are not context."""
    path = tmp_path / "short.csv"
    path.write_text("arm,phase,condition,R_u,robot_id,expired,crowd\nSC,bandit,R_u\n")
    with pytest.raises(InvalidDataError, match="row 1, column 'R_u': the row ends early"):
        read_interactions(path)
    path.write_text("arm,phase,condition,R_u,robot_id,expired,crowd\nSC,bandit,R_u,1,r1,,no\n")
    assert read_interactions(path).context_columns == ("crowd",)
    path.write_bytes(b"arm,phase,condition\n\xff\xfe,bandit,R_u\n")
    with pytest.raises(InvalidDataError, match="not UTF-8"):
        read_interactions(path)


def test_ledger_uniform_policy_and_failures(tmp_path: Path) -> None:
    """A Uniform ledger log reads as the uniform condition; a timeout failure reads as a 0."""
    from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling, Uniform

    now = [1_000.0]
    path = tmp_path / "uniform.jsonl"
    with Learner.open(path, Uniform(SPEECH_ARMS, seed=1), clock=lambda: now[0]) as learner:
        learner.reward(learner.decide().id, 1.0)
    assert [(r.phase, r.condition) for r in read_interactions(path)] == [("uniform", "uniform")]
    path = tmp_path / "timeout.db"
    options = {"reward_timeout": 10, "timeout_outcome": "failure", "clock": lambda: now[0]}
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1), **options) as learner:
        learner.decide()
        now[0] += 60
        learner.decide()
    assert [r.rewards["R_u"] for r in read_interactions(path)] == [0, None]
