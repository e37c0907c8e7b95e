"""Off-policy evaluation: interval coverage on simulated logs, replay, reward design."""

from __future__ import annotations

import numpy as np
import pytest

from speechbandit import NamedArm, ThompsonSampling, Uniform
from speechbandit.analysis import (
    Interaction,
    InteractionTable,
    always_target,
    bootstrap_estimates,
    evaluate_policy,
    replay_estimate,
    reward_design,
    reward_model,
    thompson_target,
    uniform_target,
)

BASE = np.array([0.3, 0.5, 0.6])
CROWD_EFFECT = np.array([0.2, -0.2, 0.1])
TARGET = np.array([0.1, 0.2, 0.7])


def _simulated_log(seed: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Context x ~ Bernoulli(1/2); the logging policy depends on x; reward on arm and x."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 2, n)
    logits = np.column_stack([np.zeros(n), 0.5 * x, -0.5 + x])
    mu = np.exp(logits)
    mu /= mu.sum(axis=1, keepdims=True)
    arm = (rng.random(n)[:, None] > np.cumsum(mu, axis=1)).sum(axis=1)
    reward = (rng.random(n) < BASE[arm] + CROWD_EFFECT[arm] * x).astype(float)
    return x, arm, mu[np.arange(n), arm], reward


def test_interval_coverage_on_simulated_logs() -> None:
    """The true value is inside the 95% interval in >= 90% of 200 seeded runs, per estimator."""
    truth = float(np.sum(TARGET * (BASE + 0.5 * CROWD_EFFECT)))
    n = 300
    hits = {"ips": 0, "snips": 0, "dr": 0}
    for seed in range(200):
        x, arm, mu, reward = _simulated_log(seed, n)
        rows = [
            Interaction(
                arm="abc"[a],
                phase="bandit",
                condition="R_u",
                rewards={"R_u": int(r), "R_c": None, "R_t": None},
                context={"crowd": "yes" if c else "no"},
            )
            for a, c, r in zip(arm, x, reward, strict=True)
        ]
        q = reward_model(rows, "R_u", ["a", "b", "c"], context=["crowd"])
        estimates = bootstrap_estimates(
            arm, reward, mu, np.tile(TARGET, (n, 1)), q=q, n_bootstrap=400, seed=seed
        )
        for name, estimate in estimates.items():
            hits[name] += estimate.lower <= truth <= estimate.upper
    assert all(count >= 180 for count in hits.values()), hits


def test_estimators_by_hand() -> None:
    """IPS, SNIPS and DR equal their formulas on a small log."""
    chosen = np.array([0, 1, 1, 0])
    reward = np.array([1.0, 0.0, 1.0, 1.0])
    mu = np.array([0.5, 0.25, 0.5, 0.8])
    target = np.tile([0.9, 0.1], (4, 1))
    q = np.tile([0.6, 0.4], (4, 1))
    est = bootstrap_estimates(chosen, reward, mu, target, q=q, n_bootstrap=50, seed=0)
    w = target[np.arange(4), chosen] / mu
    assert est["ips"].value == pytest.approx(np.mean(w * reward))
    assert est["snips"].value == pytest.approx(np.sum(w * reward) / np.sum(w))
    dr = np.mean(0.58 + w * (reward - q[np.arange(4), chosen]))
    assert est["dr"].value == pytest.approx(dr)
    again = bootstrap_estimates(chosen, reward, mu, target, q=q, n_bootstrap=50, seed=0)
    assert again == est


def test_bootstrap_validation() -> None:
    """Bad propensities, rewards, targets and shapes raise ValueError."""
    ok = dict(chosen=[0, 1], rewards=[1, 0], propensities=[0.5, 0.5], target=np.full((2, 2), 0.5))
    for key, value, match in [
        ("propensities", [0.0, 0.5], "propensities"),
        ("rewards", [2.0, 0.0], "rewards"),
        ("target", np.array([[0.9, 0.9], [0.5, 0.5]]), "summing to 1"),
        ("chosen", [0, 2], "arm indices"),
        ("rewards", [1.0], "agree"),
    ]:
        with pytest.raises(ValueError, match=match):
            bootstrap_estimates(**{**ok, key: value})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_bootstrap"):
        bootstrap_estimates(**ok, n_bootstrap=1)  # type: ignore[arg-type]


def _uniform_table(seed: int, n: int) -> InteractionTable:
    """A uniform log over A, B, C: R_u favours A, R_c favours C."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        arm = str(rng.choice(["A", "B", "C"]))
        rows.append(
            {
                "arm": arm,
                "phase": "uniform",
                "condition": "uniform",
                "R_u": int(rng.random() < {"A": 0.8, "B": 0.5, "C": 0.3}[arm]),
                "R_c": int(rng.random() < {"A": 0.2, "B": 0.4, "C": 0.7}[arm]),
            }
        )
    return InteractionTable.from_rows(rows)


def test_evaluate_policy_on_a_table() -> None:
    """On a uniform log, SNIPS of 'always A' is A's mean, and the uniform target's IPS the mean."""
    table = _uniform_table(1, 600)
    a_rewards = [r.rewards["R_u"] for r in table if r.arm == "A"]
    result = evaluate_policy(table, always_target("A"), signal="R_u", n_bootstrap=200)
    assert result.snips.value == pytest.approx(np.mean(a_rewards))
    assert result.snips.lower < result.snips.value < result.snips.upper
    assert result.dr is not None and abs(result.dr.value - 0.8) < 0.1
    every = evaluate_policy(table, uniform_target(["A", "B", "C"]), signal="R_u", n_bootstrap=50)
    assert every.ips.value == pytest.approx(np.mean([r.rewards["R_u"] for r in table]))
    assert every.effective_sample_size == pytest.approx(600)
    ts = thompson_target({"A": (10, 9), "B": (10, 1), "C": (10, 1)}, "TS")
    assert ts.probabilities["A"] > 0.95
    with pytest.raises(ValueError, match="not in the log"):
        evaluate_policy(table, always_target("Z"), signal="R_u")
    bandit = InteractionTable.from_rows(
        [{"arm": "A", "phase": "bandit", "condition": "R_u", "R_u": 1}]
    )
    with pytest.raises(ValueError, match="no propensity"):
        evaluate_policy(bandit, always_target("A"), signal="R_u")


def test_replay() -> None:
    """Replay of a fixed-arm learner gives that arm's mean; a learning TS finds the best arm."""
    table = _uniform_table(2, 900)
    arms = [NamedArm(a) for a in "ABC"]
    ts = replay_estimate(table, ThompsonSampling(arms, seed=5), learn_from="R_u")
    assert ts.value > 0.7 and 200 < ts.matches < 400
    cross = replay_estimate(table, ThompsonSampling(arms, seed=5), learn_from="R_u", measure="R_c")
    assert cross.value < 0.35
    uniform = replay_estimate(table, Uniform(arms, seed=1), learn_from="R_u")
    assert uniform.value == pytest.approx(0.53, abs=0.08)
    logged = InteractionTable.from_rows(
        [{"arm": "A", "phase": "bandit", "condition": "R_u", "R_u": 1, "propensity": 0.9}]
    )
    with pytest.raises(ValueError, match="uniform log"):
        replay_estimate(logged, ThompsonSampling(arms, seed=1), learn_from="R_u")
    with pytest.raises(ValueError, match="arms the policy lacks"):
        replay_estimate(table, ThompsonSampling(arms[:2], seed=1), learn_from="R_u")


def test_reward_design() -> None:
    """From one uniform log, R_u favours A and R_c favours C."""
    design = {row.signal: row for row in reward_design(_uniform_table(3, 600), n_bootstrap=200)}
    assert design["R_u"].favoured == "A" and design["R_c"].favoured == "C"
    assert design["R_u"].prob_best["A"] > 0.99
    assert sum(design["R_c"].prob_best.values()) == pytest.approx(1.0)
