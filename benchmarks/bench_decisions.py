"""Select + update per decision, six arms, on the field study's workload.

Scenario "field-study episode" (the headline): a fresh policy, 5 cold-start
pulls per arm (30), then 450 rounds of Thompson sampling while the posteriors
still move, rewards drawn from the paper's uniform-run R_u rates. Each episode
starts from a fresh policy; the 450 rounds are timed call by call (select +
update = one decision); 7 repeats, the methods interleaved within each
repeat. Reported: the mean per decision over all timed rounds and the p99 of
single decisions, and the ratio of every reference and peer to speechbandit,
all from the same run:

- plain loop: six scalar ``Generator.beta`` draws + argmax (the textbook loop);
- buffered loop: per-arm blocks of pre-drawn ``Generator.beta`` variates, an
  arm's block dropped when the arm is updated (the floor for one-at-a-time
  Python; block size ``BUFFER``);
- river ``ThompsonSampling(reward_obj=proba.Beta())`` and MABWiser
  ``predict`` + ``partial_fit`` (the ``bench`` extra).

Scenario "converged run": one policy, 20,000 decisions, no cold start: the
posteriors settle and the other arms' blocks are rarely dropped.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from _common import ARM_NAMES, ENVIRONMENT, RATES, row
from speechbandit import ColdStart, ThompsonSampling

SECTION = "per decision (select+update, 6 arms)"
EPISODE = "field-study episode"
CONVERGED = "converged run"
COLD_PULLS = 5
ROUNDS = 450
REPEATS = 7
#: Variates pre-drawn per arm by the buffered reference.
BUFFER = 16

#: One method's episode: (seed, uniforms for the rewards) -> seconds per timed decision.
Episode = Callable[[int, list[float]], list[float]]


def _uniforms(n: int, seed: int) -> list[float]:
    return np.random.default_rng(10_000 + seed).random(n).tolist()


def _cold_order(seed: int) -> list[int]:
    """The 30 cold-start pulls of a reference loop: every arm 5 times, shuffled."""
    order = np.repeat(np.arange(6), COLD_PULLS)
    np.random.default_rng(seed).shuffle(order)
    return order.tolist()


def speechbandit_episode(seed: int, u: list[float], rounds: int = ROUNDS) -> list[float]:
    """speechbandit: ``ColdStart(ThompsonSampling)``, as a robot runs it."""
    policy = ColdStart(ThompsonSampling(ENVIRONMENT.arms, seed=seed), COLD_PULLS, seed=seed + 1)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    cold = 6 * COLD_PULLS
    for i in range(cold):
        arm = policy.select()
        policy.update(arm, 1.0 if u[i] < rates[arm.name] else 0.0)
    clock = time.perf_counter
    times = []
    # policy.select and policy.update are looked up at every decision, as a Learner
    # does (after the cold start ColdStart binds the wrapped policy's methods).
    for i in range(cold, cold + rounds):
        start = clock()
        arm = policy.select()
        policy.update(arm, 1.0 if u[i] < rates[arm.name] else 0.0)
        times.append(clock() - start)
    return times


def plain_episode(seed: int, u: list[float], rounds: int = ROUNDS) -> list[float]:
    """Reference: six scalar ``Generator.beta`` draws and an argmax per decision."""
    beta = np.random.default_rng(seed).beta
    alpha_list, beta_list = [1.0] * 6, [1.0] * 6
    rates = RATES.tolist()
    for i, k in enumerate(_cold_order(seed)):
        r = 1.0 if u[i] < rates[k] else 0.0
        alpha_list[k] += r
        beta_list[k] += 1.0 - r
    clock = time.perf_counter
    times = []
    for i in range(6 * COLD_PULLS, 6 * COLD_PULLS + rounds):
        start = clock()
        best, choice = -1.0, 0
        for k in range(6):
            draw = beta(alpha_list[k], beta_list[k])
            if draw > best:
                best, choice = draw, k
        r = 1.0 if u[i] < rates[choice] else 0.0
        alpha_list[choice] += r
        beta_list[choice] += 1.0 - r
        times.append(clock() - start)
    return times


def buffered_episode(seed: int, u: list[float], rounds: int = ROUNDS) -> list[float]:
    """Reference: per-arm buffers of ``BUFFER`` pre-drawn variates, dropped on update."""
    beta = np.random.default_rng(seed).beta
    alpha_list, beta_list = [1.0] * 6, [1.0] * 6
    buffers: list[list[float]] = [[] for _ in range(6)]
    rates = RATES.tolist()
    for i, k in enumerate(_cold_order(seed)):
        r = 1.0 if u[i] < rates[k] else 0.0
        alpha_list[k] += r
        beta_list[k] += 1.0 - r
    clock = time.perf_counter
    times = []
    for i in range(6 * COLD_PULLS, 6 * COLD_PULLS + rounds):
        start = clock()
        best, choice = -1.0, 0
        for k in range(6):
            buffer = buffers[k]
            if not buffer:
                buffer = buffers[k] = beta(alpha_list[k], beta_list[k], BUFFER).tolist()
            draw = buffer.pop()
            if draw > best:
                best, choice = draw, k
        r = 1.0 if u[i] < rates[choice] else 0.0
        alpha_list[choice] += r
        beta_list[choice] += 1.0 - r
        buffers[choice] = []
        times.append(clock() - start)
    return times


def river_episode(seed: int, u: list[float], rounds: int = ROUNDS) -> list[float]:
    """Peer: river's ThompsonSampling over Beta posteriors (pull + update)."""
    from river import bandit, proba

    policy = bandit.ThompsonSampling(reward_obj=proba.Beta(), seed=seed)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    for i, k in enumerate(_cold_order(seed)):
        policy.update(ARM_NAMES[k], u[i] < rates[ARM_NAMES[k]])
    clock = time.perf_counter
    times = []
    for i in range(6 * COLD_PULLS, 6 * COLD_PULLS + rounds):
        start = clock()
        arm = policy.pull(ARM_NAMES)
        policy.update(arm, u[i] < rates[arm])
        times.append(clock() - start)
    return times


def mabwiser_episode(seed: int, u: list[float], rounds: int = ROUNDS) -> list[float]:
    """Peer: MABWiser's Thompson sampling (predict + partial_fit), fitted on the cold start."""
    from mabwiser.mab import MAB, LearningPolicy

    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    order = _cold_order(seed)
    mab = MAB(ARM_NAMES, LearningPolicy.ThompsonSampling(), seed=seed)
    mab.fit(
        [ARM_NAMES[k] for k in order],
        [int(u[i] < rates[ARM_NAMES[k]]) for i, k in enumerate(order)],
    )
    clock = time.perf_counter
    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(6 * COLD_PULLS, 6 * COLD_PULLS + rounds):
            start = clock()
            arm = mab.predict()
            mab.partial_fit([arm], [int(u[i] < rates[arm])])
            times.append(clock() - start)
    return times


METHODS: dict[str, Episode] = {
    "speechbandit": speechbandit_episode,
    "plain": plain_episode,
    "buffered": buffered_episode,
    "river": river_episode,
    "mabwiser": mabwiser_episode,
}


def episodes(repeats: int = REPEATS, methods: dict[str, Episode] = METHODS) -> dict[str, Any]:
    """Every method's timed decisions over ``repeats`` interleaved field-study episodes."""
    times: dict[str, list[float]] = {name: [] for name in methods}
    means: dict[str, list[float]] = {name: [] for name in methods}
    for repeat in range(repeats):
        u = _uniforms(6 * COLD_PULLS + ROUNDS, repeat)
        for name, episode in methods.items():
            got = episode(repeat, u)
            times[name].extend(got)
            means[name].append(float(np.mean(got)))
    return {
        name: {
            "mean": float(np.mean(samples)),
            "p99": float(np.percentile(samples, 99)),
            "best_episode": min(means[name]),
            "median_episode": float(np.median(means[name])),
        }
        for name, samples in times.items()
    }


def converged(decisions: int = 20_000) -> dict[str, float]:
    """One speechbandit policy, ``decisions`` decisions: mean and p99 per decision."""
    policy = ThompsonSampling(ENVIRONMENT.arms, seed=1)
    rates = dict(zip(ENVIRONMENT.arms, RATES.tolist(), strict=True))
    u = _uniforms(decisions, 99)
    clock = time.perf_counter
    times = []
    for i in range(decisions):
        start = clock()
        arm = policy.select()
        policy.update(arm, 1.0 if u[i] < rates[arm] else 0.0)
        times.append(clock() - start)
    return {"mean": float(np.mean(times)), "p99": float(np.percentile(times, 99))}


LABELS = {
    "plain": "reference: plain loop, 6 scalar Generator.beta + argmax",
    "buffered": f"reference: buffered draws ({BUFFER} per arm, dropped on update)",
    "river": "river 0.27 ThompsonSampling(proba.Beta())",
    "mabwiser": "MABWiser 2.7 predict + partial_fit",
}
TARGETS = {"buffered": (1.0, ">= 1x"), "river": (4.0, ">= 4x"), "mabwiser": (40.0, ">= 40x")}


def run() -> list[dict[str, Any]]:
    us = 1e6
    result = episodes()
    ours = result["speechbandit"]
    rows = [
        row(
            SECTION,
            f"{EPISODE}: speechbandit ColdStart(ThompsonSampling), mean",
            ours["mean"] * us,
            "us",
            note=f"30 cold-start pulls, then {ROUNDS} timed rounds; {REPEATS} interleaved "
            f"episodes; episode means: best {ours['best_episode'] * us:.2f}, "
            f"median {ours['median_episode'] * us:.2f} us",
        ),
        row(
            SECTION,
            f"{EPISODE}: speechbandit p99 of single decisions",
            ours["p99"] * us,
            "us",
            target="<= 6",
        ),
    ]
    for name, label in LABELS.items():
        peer = result[name]
        ratio = peer["mean"] / ours["mean"]
        need = TARGETS.get(name)
        rows.append(
            row(
                SECTION,
                f"{EPISODE}: {label}, mean",
                peer["mean"] * us,
                "us",
                ratio=ratio,
                target=None if need is None else need[1],
                met=None if need is None else ratio >= need[0],
                note=f"ratio = {name} / speechbandit; p99 {peer['p99'] * us:.1f} us; "
                f"episode means: best {peer['best_episode'] * us:.2f}, "
                f"median {peer['median_episode'] * us:.2f} us",
            )
        )
    long = converged()
    rows.append(
        row(
            SECTION,
            f"{CONVERGED}: speechbandit ThompsonSampling, mean (20,000 decisions)",
            long["mean"] * us,
            "us",
            note=f"p99 {long['p99'] * us:.1f} us; one policy, no cold start, posteriors settled",
        )
    )
    return rows


if __name__ == "__main__":
    for item in run():
        ratio = "" if item["ratio"] is None else f"{item['ratio']:.2f}"
        print(f"{item['name']:<90} {item['value']:9.3f} {item['unit']} {ratio:>7} {item['note']}")
