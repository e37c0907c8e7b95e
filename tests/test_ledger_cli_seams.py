"""``speechbandit ledger show`` for contextual policies, ``ledger export``, and the console's
status of a contextual policy (issue 25 items 6 and 9)."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import pytest

from speechbandit import (
    PAPER_CONTEXT,
    SPEECH_ARMS,
    Learner,
    LinUCB,
    LogisticThompson,
    StratifiedThompson,
    ThompsonSampling,
)
from speechbandit.cli import main
from speechbandit.console import Console, OperatorContext


def _contextual_store(path: Path, policy: object) -> Path:
    """16 visitors: slow speech succeeds in a crowd, nothing else does."""
    with Learner.open(path, policy) as learner:  # type: ignore[arg-type]
        for i in range(16):
            crowd = "yes" if i % 2 else "no"
            decision = learner.decide({"crowd": crowd, "group": "single"})
            success = crowd == "yes" and decision.arm.name.startswith("S")
            learner.reward(decision.id, 1.0 if success else 0.0)
            learner.reward(decision.id, 2 / 3, signal="graded")
    return path


@pytest.mark.parametrize(
    "make",
    [
        lambda: LogisticThompson(SPEECH_ARMS, PAPER_CONTEXT, seed=2),
        lambda: StratifiedThompson(SPEECH_ARMS, ["crowd"], spec=PAPER_CONTEXT, seed=2),
        lambda: LinUCB(SPEECH_ARMS, PAPER_CONTEXT, seed=2),
    ],
    ids=["logistic-thompson", "stratified-thompson", "linucb"],
)
def test_ledger_show_predicts_each_arm_of_a_contextual_policy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: object
) -> None:
    """Not 'keeps no posterior': per-arm predicted success with an interval, for the visitor
    mix or a chosen context, rounded to two decimals."""
    store = _contextual_store(tmp_path / "ctx.db", make())  # type: ignore[operator]
    assert main(["ledger", "show", str(store)]) == 0
    mix = capsys.readouterr().out
    assert "predicted success for the visitor mix so far" in mix
    assert "95% interval" in mix
    rows = {line.split()[0]: line.split()[1:] for line in mix.splitlines() if line[:2] in
            {a.name for a in SPEECH_ARMS}}  # fmt: skip
    assert set(rows) == {a.name for a in SPEECH_ARMS}
    for predicted, low, high in rows.values():
        assert len(predicted) == 4  # 0.xx
        assert float(low.strip("[,")) <= float(predicted) <= float(high.strip("]"))
    assert main(["ledger", "show", str(store), "--context", "crowd=yes"]) == 0
    crowd = capsys.readouterr().out
    assert "predicted success for crowd=yes" in crowd
    assert crowd != mix
    assert main(["ledger", "show", str(store), "--context", "crowd=maybe"]) == 1
    assert "'crowd' has no level 'maybe'" in capsys.readouterr().err


def test_the_console_status_predicts_for_the_mix_and_the_next_visitor(tmp_path: Path) -> None:
    """The operator's status of a contextual policy is not an empty table."""
    store = _contextual_store(
        tmp_path / "ctx.jsonl", LogisticThompson(SPEECH_ARMS, PAPER_CONTEXT, seed=2)
    )
    with Learner.open(store) as learner:
        console = Console(learner)
        status = console.status()
        assert status["posteriors"] == [] and status["next_visitor"] is None  # no Beta per arm
        mix = status["predictions"]
        assert [p["arm"] for p in mix["arms"]] == [a.name for a in SPEECH_ARMS]
        for p in mix["arms"]:
            assert p["interval"][0] <= p["probability"] <= p["interval"][1]
        operator = OperatorContext()
        operator.set(crowd="yes")
        ahead = console.status(operator.context())["next_visitor"]
        assert ahead["context"] == {"crowd": "yes"}
        assert ahead["arms"] != mix["arms"]
        assert console.status({"crowd": "maybe"})["next_visitor"] is None  # unknown: none
    with Learner.open(tmp_path / "plain.jsonl", ThompsonSampling(SPEECH_ARMS, seed=1)) as plain:
        assert Console(plain).status()["predictions"] is None  # its posteriors say it all


def test_ledger_export_writes_every_decision_as_csv_and_parquet(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Arm, context, propensity and every reward, one row per decision; nothing overwritten."""
    store = _contextual_store(tmp_path / "ctx.db", ThompsonSampling(SPEECH_ARMS, seed=2))
    assert main(["ledger", "export", str(store)]) == 0
    assert "exported 16 decisions" in capsys.readouterr().out
    with (tmp_path / "ctx.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 16
    assert {"arm", "propensity", "R_u", "graded", "crowd", "group"} <= set(rows[0])
    assert rows[1]["crowd"] == "yes" and 0 < float(rows[1]["propensity"]) <= 1
    assert main(["ledger", "export", str(store)]) == 1  # it exists now
    assert "exists" in capsys.readouterr().err
    pytest.importorskip("pyarrow")
    import pyarrow.parquet as parquet

    out = tmp_path / "decisions.parquet"
    assert main(["ledger", "export", str(store), "--format", "parquet", "--out", str(out)]) == 0
    table = parquet.read_table(out).to_pylist()
    assert len(table) == 16 and table[1]["crowd"] == "yes"
    assert table[0]["R_u"] in (0.0, 1.0) and table[0]["graded"] == pytest.approx(2 / 3)


def test_parquet_without_pyarrow_names_the_extra(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    store = _contextual_store(tmp_path / "ctx.db", ThompsonSampling(SPEECH_ARMS, seed=2))
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import pyarrow fails
    out = tmp_path / "x.parquet"
    assert main(["ledger", "export", str(store), "--format", "parquet", "--out", str(out)]) == 1
    assert "extra 'sweep'" in capsys.readouterr().err
    assert not out.exists()
