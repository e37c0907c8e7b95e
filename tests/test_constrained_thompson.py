"""ConstrainedThompson (issue 25 item 10): maximise one signal, keep another above a floor."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, ConstrainedThompson, Learner, policy_from_dict
from speechbandit.errors import InvalidArgumentError, InvalidRewardError
from speechbandit.ledger import replay as replay_store

# The world: FC is best on R_u but almost never closes the talk (R_c); NC is second on R_u
# and closes it often. With R_c >= 0.3 required, NC is the arm to play.
R_U = {"SC": 0.30, "SD": 0.35, "NC": 0.60, "ND": 0.40, "FC": 0.80, "FD": 0.45}
R_C = {"SC": 0.50, "SD": 0.50, "NC": 0.60, "ND": 0.50, "FC": 0.05, "FD": 0.10}


def _run(policy: ConstrainedThompson, rounds: int, seed: int) -> list[str]:
    rng = np.random.default_rng(seed)
    played = []
    for _ in range(rounds):
        arm = policy.select().name
        played.append(arm)
        policy.update(arm, float(rng.random() < R_U[arm]),
                      rewards={"R_c": float(rng.random() < R_C[arm])})  # fmt: skip
    return played


def test_a_simulation_keeps_the_constraint_and_finds_the_best_feasible_arm() -> None:
    shares = []
    closure = []
    for seed in range(3):
        policy = ConstrainedThompson(SPEECH_ARMS, objective="R_u", constraints={"R_c": 0.3},
                                     seed=seed)  # fmt: skip
        played = _run(policy, 600, seed)
        last = played[300:]
        shares.append(last.count("NC") / len(last))
        closure.append(float(np.mean([R_C[a] for a in last])))
        assert last.count("FC") / len(last) < 0.1  # the unconstrained best is avoided
    assert min(closure) >= 0.3  # the constraint held over the second half
    assert np.mean(shares) > 0.6


def test_unconstrained_thompson_would_break_the_constraint() -> None:
    """The same world without the floor: FC wins and R_c falls below 0.3 (why the policy exists)."""
    policy = ConstrainedThompson(SPEECH_ARMS, objective="R_u", constraints={"R_c": 0.0}, seed=0)
    last = _run(policy, 600, 0)[300:]
    assert np.mean([R_C[a] for a in last]) < 0.3


def test_exact_propensities_agree_with_monte_carlo_and_with_selection() -> None:
    policy = ConstrainedThompson(SPEECH_ARMS, constraints={"R_c": 0.3}, seed=4)
    _run(policy, 40, 4)
    exact = policy.propensities()
    mc = ConstrainedThompson.from_dict({**policy.to_dict(), "config": {
        **policy.to_dict()["config"], "propensity_draws": 200_000}})  # fmt: skip
    sampled = mc.propensities()
    assert abs(sum(exact.values()) - 1) < 1e-9
    assert max(abs(exact[a] - sampled[a]) for a in exact) < 0.01
    counts = {a.name: 0 for a in SPEECH_ARMS}
    clone = policy_from_dict(policy.to_dict())
    for _ in range(4000):
        counts[clone.select().name] += 1
    assert max(abs(counts[a] / 4000 - exact[a]) for a in exact) < 0.03


def test_when_no_arm_is_feasible_the_most_feasible_is_played() -> None:
    policy = ConstrainedThompson(SPEECH_ARMS[:3], constraints={"R_c": 0.9}, seed=0)
    for _ in range(40):
        policy.update("SC", 1.0, rewards={"R_c": 0.0})
        policy.update("SD", 1.0, rewards={"R_c": 0.5})
        policy.update("NC", 0.0, rewards={"R_c": 0.7})
    shares = policy.propensities()
    assert shares["NC"] > 0.95  # worst on the objective, but the closest to its floor
    assert policy.select().name == "NC"


def test_bad_arguments_are_refused_by_name_and_change_nothing() -> None:
    with pytest.raises(InvalidArgumentError, match="constraints must map"):
        ConstrainedThompson(SPEECH_ARMS, constraints={})
    with pytest.raises(InvalidArgumentError, match="is the objective"):
        ConstrainedThompson(SPEECH_ARMS, objective="R_c", constraints={"R_c": 0.3})
    with pytest.raises(InvalidArgumentError, match=r"constraints\['R_c'\]"):
        ConstrainedThompson(SPEECH_ARMS, constraints={"R_c": 1.5})
    policy = ConstrainedThompson(SPEECH_ARMS, constraints={"R_c": 0.3}, seed=0)
    before = policy.to_dict()
    with pytest.raises(InvalidRewardError):
        policy.update("SC", 1.0, rewards={"R_c": 2.0})
    assert policy.to_dict() == before


def test_a_learner_teaches_it_every_signal_and_replays_it(tmp_path: Path) -> None:
    """The Learner passes the decision's stored rewards; resuming and replaying agree."""
    policy = ConstrainedThompson(SPEECH_ARMS, objective="R_u", constraints={"R_c": 0.3}, seed=3)
    path = tmp_path / "ct.db"
    clock = iter(range(10**6, 2 * 10**6, 7))
    rng = np.random.default_rng(3)
    with Learner.open(path, policy, learn_from="R_u", clock=lambda: float(next(clock))) as ledger:
        for _ in range(25):
            decision = ledger.decide()
            arm = decision.arm.name
            ledger.reward(decision.id, float(rng.random() < R_C[arm]), signal="R_c")
            ledger.reward(decision.id, float(rng.random() < R_U[arm]))
        live = ledger.policy.to_dict()
    learnt = policy_from_dict(live).beliefs()["R_c"]
    assert sum(b.alpha + b.beta - 2 for b in learnt.values()) == pytest.approx(25)
    with Learner.open(path, readonly=True) as again:
        assert json.dumps(again.policy.to_dict()["state"]["alpha"]) == json.dumps(
            live["state"]["alpha"]
        )
    assert replay_store(path).to_dict()["state"]["beta"] == live["state"]["beta"]
