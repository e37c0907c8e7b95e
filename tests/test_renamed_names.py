"""Names renamed for one definition per name, and fixed call shapes, keep working a release."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.demo import VisitorPopulation

RENAMED = [
    ("speechbandit.adapters.speech", "check_text", "check_speech_text"),
    ("speechbandit.adapters.gpt", "Turn", "ChatTurn"),
    ("speechbandit.adapters.gpt", "ROLES", "CHAT_ROLES"),
    ("speechbandit.adapters.gpt.responder", "Role", "ChatRole"),
    ("speechbandit.adapters.gpt.knowledge", "KINDS", "PLACE_KINDS"),
    ("speechbandit.analysis.ope", "replay", "replay_estimate"),
    ("speechbandit.sim", "plot_arm_share", "plot_simulated_arm_share"),
    ("speechbandit.sim.results", "plot_cumulative_reward", "plot_simulated_cumulative_reward"),
    ("speechbandit.testing.strategies", "Reward", "RewardStep"),
]


@pytest.mark.parametrize("module, old, new", RENAMED)
def test_an_old_name_warns_and_is_the_new_one(module: str, old: str, new: str) -> None:
    """module.old is module.new, with a DeprecationWarning naming the new name."""
    found = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=f"use {module}.{new}"):
        value = getattr(found, old)
    assert value is getattr(found, new)


def test_the_demo_moved_to_the_study_wing() -> None:
    """speechbandit.robot.demo.X is speechbandit.demo.X, with a warning."""
    import speechbandit.demo as demo
    import speechbandit.robot.demo as old

    with pytest.warns(DeprecationWarning, match="speechbandit.demo"):
        assert old.run_demo is demo.run_demo


def test_visitor_population_takes_seed_by_keyword() -> None:
    """VisitorPopulation(5) still works, warns, and is VisitorPopulation(seed=5)."""
    with pytest.warns(DeprecationWarning, match="seed="):
        old = VisitorPopulation(5)  # type: ignore[arg-type]
    assert old.arrive().context == VisitorPopulation(seed=5).arrive().context


def test_console_rate_takes_the_decision_first(tmp_path: Path) -> None:
    """Console.rate(decision_id, rating, who=) like Robot.rate; the 0.1 order warns."""
    pytest.importorskip("starlette")
    from speechbandit.console import Console

    path = tmp_path / "l.db"
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1), learn_from="R_c") as learner:
        console = Console(learner)
        for who in ("entrance", "old order"):
            with console.lock:
                decision = learner.decide()
            if who == "entrance":
                result = console.rate(decision.id, "6", who=who)
            else:
                with pytest.warns(DeprecationWarning, match="Robot.rate's order"):
                    result = console.rate(who, decision.id, "6")
            assert result["by"] == who and result["rating"] == 6
