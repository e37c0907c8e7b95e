"""Contextual policies side by side: regret at 480, 3,000 and 10,000 visitors; cost per decision.

    pip install -e '.[bench]'
    python benchmarks/contextual.py [--quick] [--json FILE]

Two worlds: the paper's contextual environment (``paper_contextual_environment("R_u")``:
its significant GLM effects on the uniform run's rates) and one with strong planted
arm x context effects (every kind of visitor has another best arm). Every
replication is a fresh study: 30 cold-start pulls (5 per arm, random order), then
the policy; regret is expected regret against each visitor's best arm, read at
480 (the field study's horizon), 3,000 and 10,000 visitors of the same runs.

speechbandit's policies run vectorised (``simulate``); the peers, Vowpal Wabbit's
``--cb_explore_adf`` (``--squarecb`` and ``--epsilon 0.05``; the context as a shared
namespace ``U`` crossed with the action namespace ``A``: ``-q UA``) and MABWiser's
``LinTS``, run one decision at a time through their Python APIs, with fewer
replications (printed beside each row). Per-decision cost is measured on the
field-study episode (a fresh policy, 30 cold-start pulls, 450 rounds while the
posteriors still move), select plus update, mean and p99 of the CPU time of the
calling thread (the machine these figures come from is shared, so wall-clock
times there measure the other processes as much as ours).

Installs nothing; prints Markdown tables (the ones docs/benchmarks.md shows).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from speechbandit import (
    SPEECH_ARMS,
    LinUCB,
    LogisticThompson,
    StratifiedThompson,
    ThompsonSampling,
)
from speechbandit.context import PAPER_CONTEXT
from speechbandit.sim import (
    ContextualEnvironment,
    paper_contextual_environment,
    paper_environment,
    simulate,
)

HORIZONS = (480, 3000, 10_000)
COLD = 5  # pulls per arm
ARMS = [arm.name for arm in SPEECH_ARMS]


def planted_environment() -> ContextualEnvironment:
    """The paper's rates as intercepts, plus strong arm x context effects (log-odds)."""
    rates = paper_environment("R_u").rates
    intercepts = {a: math.log(p / (1 - p)) for a, p in rates.items()}
    effects = {
        "ND:group=single": 2.5,
        "FC:group=single": -1.5,
        "FC:crowd": -2.0,
        "SD:crowd": 1.5,
        "NC:motivation=education": 3.0,
        "SC:ask_direction": 2.5,
        "FD:motivation=experiment": 1.5,
    }
    return ContextualEnvironment({arm: intercepts[arm.name] for arm in SPEECH_ARMS}, effects)


# -- our policies, vectorised ----------------------------------------------------

OURS: list[tuple[str, str, dict[str, Any]]] = [
    ("context-free Thompson sampling", "thompson", {}),
    ("LogisticThompson (full covariance, default)", "logistic-thompson", {}),
    ("LogisticThompson, diagonal covariance", "logistic-thompson", {"covariance": "diagonal"}),
    ("LogisticThompson, exploration=1 (textbook)", "logistic-thompson", {"exploration": 1.0}),
    ("StratifiedThompson, partial pooling", "stratified-thompson", {}),
    ("StratifiedThompson, no pooling (32 strata)", "stratified-thompson", {"pooling": "none"}),
    ("LinUCB (alpha=0.5)", "linucb", {}),
]


def ours(env: Any, replications: int, total: int, seed: int) -> dict[str, Any]:
    out = {}
    for label, name, options in OURS:
        reps = replications
        start = time.perf_counter()
        result = simulate(
            name, env, rounds=total - COLD * 6, cold_start=COLD, replications=reps,
            seed=seed, **options,
        )  # fmt: skip
        out[label] = _horizons(result.cumulative_regret, time.perf_counter() - start)
        print(f"  {label}: {out[label]['mean']} ({out[label]['seconds']:.0f} s)", file=sys.stderr)
    return out


def _horizons(cumulative: np.ndarray, seconds: float) -> dict[str, Any]:
    means, errors = [], []
    for horizon in HORIZONS:
        if horizon <= cumulative.shape[1]:
            column = cumulative[:, horizon - 1]
            means.append(float(column.mean()))
            errors.append(float(column.std(ddof=1) / math.sqrt(column.size)))
    return {
        "mean": means,
        "se": errors,
        "replications": int(cumulative.shape[0]),
        "seconds": seconds,
    }


# -- the peers, one decision at a time --------------------------------------------


def _visitors(env: Any, rng: np.random.Generator, total: int) -> tuple[list[dict[str, Any]], Any]:
    contexts = env.draw_contexts(rng, 1, total)
    visitors = [env.context_at(contexts, 0, t) for t in range(total)]
    p = np.array([env.probabilities(t, {f: v[:, t] for f, v in contexts.items()})[0]
                  for t in range(total)])  # fmt: skip
    return visitors, p


def _level(value: Any) -> str:
    return "yes" if value is True else "no" if value is False else str(value)


class VWPolicy:
    """Vowpal Wabbit cb_explore_adf: context as shared namespace U, arms as namespace A."""

    def __init__(self, flags: str, seed: int) -> None:
        import vowpalwabbit

        self.vw = vowpalwabbit.Workspace(
            f"--cb_explore_adf {flags} -q UA --quiet --random_seed {seed}"
        )
        self.rng = np.random.default_rng(seed)
        self.actions = [f"|A arm={a} rate={a[0]} verbosity={a[1]}" for a in ARMS]
        self.cache: dict[tuple[Any, ...], str] = {}

    def _shared(self, context: dict[str, Any]) -> str:
        key = tuple(context.items())
        text = self.cache.get(key)
        if text is None:
            text = "shared |U " + " ".join(f"{k}={_level(v)}" for k, v in context.items())
            self.cache[key] = text
        return text

    def choose(self, context: dict[str, Any]) -> tuple[int, float]:
        pmf = np.asarray(self.vw.predict([self._shared(context), *self.actions]), dtype=float)
        pmf = pmf / pmf.sum()
        i = int(self.rng.choice(len(pmf), p=pmf))
        return i, float(pmf[i])

    def learn(self, context: dict[str, Any], i: int, probability: float, reward: float) -> None:
        lines = [self._shared(context), *self.actions]
        lines[i + 1] = f"0:{-reward}:{probability} {self.actions[i]}"
        self.vw.learn(lines)


class LinTSPolicy:
    """MABWiser's LinTS on the paper's one-hot context (the first 30 pulls fit it)."""

    def __init__(self, seed: int) -> None:
        from mabwiser.mab import MAB, LearningPolicy

        self.mab = MAB(arms=list(ARMS), learning_policy=LearningPolicy.LinTS(alpha=1.0), seed=seed)
        self.fitted = False
        self.log: tuple[list[str], list[float], list[list[float]]] = ([], [], [])

    @staticmethod
    def features(context: dict[str, Any]) -> list[float]:
        seen = {k: _level(v) for k, v in context.items()}
        return PAPER_CONTEXT.encode(seen)[1:].tolist()

    def choose(self, context: dict[str, Any]) -> int:
        return ARMS.index(self.mab.predict([self.features(context)]))

    def learn(self, context: dict[str, Any], i: int, reward: float) -> None:
        if self.fitted:
            self.mab.partial_fit([ARMS[i]], [reward], [self.features(context)])
            return
        decisions, rewards, contexts = self.log
        decisions.append(ARMS[i])
        rewards.append(reward)
        contexts.append(self.features(context))


def _peer_run(env: Any, make: Callable[[int], Any], kind: str, seed: int, total: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    visitors, p = _visitors(env, rng, total)
    order = rng.permutation(np.repeat(np.arange(6), COLD))
    uniforms = rng.random(total)
    policy = make(seed)
    regret = np.empty(total)
    for t in range(total):
        context = visitors[t]
        probability = 1.0
        if t < order.size:
            i = int(order[t])
        elif kind == "vw":
            i, probability = policy.choose(context)
        else:
            if not policy.fitted:
                policy.mab.fit(*policy.log)
                policy.fitted = True
            i = policy.choose(context)
        reward = float(uniforms[t] < p[t, i])
        regret[t] = p[t].max() - p[t, i]
        if kind == "vw":
            if t < order.size:
                probability = 1.0 / 6.0
            policy.learn(context, i, probability, reward)
        else:
            policy.learn(context, i, reward)
    return np.cumsum(regret)


PEERS: list[tuple[str, str, Callable[[int], Any]]] = [
    ("VW cb_explore_adf --squarecb", "vw", lambda s: VWPolicy("--squarecb", s)),
    ("VW cb_explore_adf --epsilon 0.05", "vw", lambda s: VWPolicy("--epsilon 0.05", s)),
    ("MABWiser LinTS", "lints", LinTSPolicy),
]


def peers(env: Any, replications: dict[str, int], total: int, seed: int) -> dict[str, Any]:
    out = {}
    for label, kind, make in PEERS:
        reps = replications[kind]
        start = time.perf_counter()
        runs = [_peer_run(env, make, kind, seed + r, total) for r in range(reps)]
        out[label] = _horizons(np.array(runs), time.perf_counter() - start)
        print(f"  {label}: {out[label]['mean']} ({out[label]['seconds']:.0f} s)", file=sys.stderr)
    return out


# -- cost per decision -------------------------------------------------------------


def per_decision(rounds: int = 450, episodes: int = 6) -> dict[str, dict[str, float]]:
    """Microseconds for select + update on the field-study episode (mean, p99)."""
    env = paper_contextual_environment("R_u")
    makers: dict[str, Callable[[int], Any]] = {
        "context-free Thompson sampling": lambda s: ThompsonSampling(SPEECH_ARMS, seed=s),
        "LogisticThompson (full covariance, default)": lambda s: LogisticThompson(
            SPEECH_ARMS, seed=s
        ),
        "LogisticThompson, diagonal covariance": lambda s: LogisticThompson(
            SPEECH_ARMS, covariance="diagonal", seed=s
        ),
        "StratifiedThompson, partial pooling": lambda s: StratifiedThompson(SPEECH_ARMS, seed=s),
        "LinUCB (alpha=0.5)": lambda s: LinUCB(SPEECH_ARMS, seed=s),
    }
    out: dict[str, dict[str, float]] = {}
    clock = time.thread_time_ns
    for label, make in makers.items():
        times = []
        for episode in range(episodes):
            rng = np.random.default_rng(episode)
            visitors, p = _visitors(env, rng, 30 + rounds)
            visitors = [{k: _level(v) for k, v in c.items()} for c in visitors]
            policy = make(episode)
            for t, context in enumerate(visitors):
                if t < 30:
                    policy.update(ARMS[t % 6], float(rng.random() < p[t, t % 6]), context=context)
                    continue
                start = clock()
                arm = policy.select(context)
                policy.update(arm, float(rng.random() < 0.6), context=context)
                times.append(clock() - start)
        out[label] = _summary(times, 1e-3)
    for label, kind, make in PEERS:
        times = []
        for episode in range(2 if kind == "lints" else episodes):
            rng = np.random.default_rng(episode)
            visitors, p = _visitors(env, rng, 30 + rounds)
            policy = make(episode)
            for t, context in enumerate(visitors):
                if t < 30:
                    if kind == "vw":
                        policy.learn(context, t % 6, 1 / 6, float(rng.random() < 0.6))
                    else:
                        policy.learn(context, t % 6, float(rng.random() < 0.6))
                    continue
                if kind == "lints" and not policy.fitted:
                    policy.mab.fit(*policy.log)
                    policy.fitted = True
                start = clock()
                if kind == "vw":
                    i, probability = policy.choose(context)
                    policy.learn(context, i, probability, float(rng.random() < 0.6))
                else:
                    i = policy.choose(context)
                    policy.learn(context, i, float(rng.random() < 0.6))
                times.append(clock() - start)
        out[label] = _summary(times, 1e-3)
    return out


def propensity_cost() -> dict[str, dict[str, float]]:
    """Microseconds per propensities() call, and the largest error (bound or standard error)."""
    env = paper_contextual_environment("R_u")
    rng = np.random.default_rng(0)
    visitors, p = _visitors(env, rng, 480)
    visitors = [{k: _level(v) for k, v in c.items()} for c in visitors]
    policies = {
        "LogisticThompson full (default), exact (Genz)": LogisticThompson(SPEECH_ARMS, seed=0),
        "LogisticThompson diagonal, exact (quadrature)": LogisticThompson(
            SPEECH_ARMS, covariance="diagonal", seed=0
        ),
        "StratifiedThompson, exact (Beta quadrature)": StratifiedThompson(SPEECH_ARMS, seed=0),
    }
    out = {}
    for label, policy in policies.items():
        times, errors = [], []
        for t, context in enumerate(visitors):
            arm = policy.select(context)
            policy.update(arm, float(rng.random() < p[t, ARMS.index(arm.name)]), context=context)
            if t % 12 == 0:
                start = time.thread_time_ns()
                policy.propensities(context)
                times.append(time.thread_time_ns() - start)
                if "Genz" in label:
                    estimate = policy.propensities_with_error(context, method="exact")
                    errors.append(estimate.max_standard_error)
        out[label] = {**_summary(times, 1e-3), "max_se": max(errors) if errors else 0.0}
    full = policies["LogisticThompson full (default), exact (Genz)"]
    times, errors = [], []
    for t, context in enumerate(visitors[:60]):
        start = time.thread_time_ns()
        estimate = full.propensities_with_error(context, seed=t)
        times.append(time.thread_time_ns() - start)
        errors.append(estimate.max_standard_error)
    out["LogisticThompson full, Monte Carlo (10,240 draws, the cross-check)"] = {
        **_summary(times, 1e-3),
        "max_se": max(errors),
    }
    return out


def _summary(times: list[float], unit: float = 1e-6) -> dict[str, float]:
    values = np.array(times) * unit
    return {"mean_us": float(values.mean()), "p99_us": float(np.quantile(values, 0.99))}


# -- the report ---------------------------------------------------------------------


def table(results: dict[str, Any], costs: dict[str, dict[str, float]]) -> str:
    lines = [
        "| method | T = 480 | T = 3,000 | T = 10,000 | replications "
        "| CPU us/decision (mean, p99) |",
        "|---|---|---|---|---|---|",
    ]
    for label, row in results.items():
        cells = [f"{m:.1f} ± {e:.1f}" for m, e in zip(row["mean"], row["se"], strict=True)]
        cells += [""] * (3 - len(cells))
        cost = costs.get(label)
        money = f"{cost['mean_us']:.0f}, {cost['p99_us']:.0f}" if cost else ""
        lines.append(f"| {label} | {' | '.join(cells)} | {row['replications']} | {money} |")
    return "\n".join(lines)


def targets(results: dict[str, Any], costs: dict[str, dict[str, float]]) -> list[str]:
    ts = results["context-free Thompson sampling"]["mean"]
    lt = results["LogisticThompson (full covariance, default)"]["mean"]
    vw = results["VW cb_explore_adf --squarecb"]["mean"]
    lin = results["LinUCB (alpha=0.5)"]["mean"]
    pooled = results["StratifiedThompson, partial pooling"]["mean"]
    unpooled = results["StratifiedThompson, no pooling (32 strata)"]["mean"]
    precise = [
        label
        for label in (
            "context-free Thompson sampling",
            "LogisticThompson (full covariance, default)",
            "VW cb_explore_adf --squarecb",
            "LinUCB (alpha=0.5)",
        )
        if all(
            e < m / 10 for m, e in zip(results[label]["mean"], results[label]["se"], strict=True)
        )
    ]
    checks = [
        (f"LogisticThompson <= TS at 480: {lt[0]:.1f} vs {ts[0]:.1f}", lt[0] <= ts[0]),
        (f"<= 0.35x TS at 10,000: {lt[2] / ts[2]:.2f}x", lt[2] <= 0.35 * ts[2]),
        (
            "below VW --squarecb at every horizon: "
            + ", ".join(f"{a:.1f} vs {b:.1f}" for a, b in zip(lt, vw, strict=True)),
            all(a < b for a, b in zip(lt, vw, strict=True)),
        ),
        (
            "below LinUCB at every horizon: "
            + ", ".join(f"{a:.1f} vs {b:.1f}" for a, b in zip(lt, lin, strict=True)),
            all(a < b for a, b in zip(lt, lin, strict=True)),
        ),
        (
            "standard error below a tenth of the mean (TS, LogisticThompson, VW --squarecb, "
            f"LinUCB) at every horizon: {len(precise)} of 4",
            len(precise) == 4,
        ),
        (
            "partial pooling beats unpooled strata at every horizon: "
            + ", ".join(f"{a:.1f} vs {b:.1f}" for a, b in zip(pooled, unpooled, strict=True)),
            all(a < b for a, b in zip(pooled, unpooled, strict=True)),
        ),
    ]
    for label, limit in (
        ("LogisticThompson (full covariance, default)", 30),
        ("LogisticThompson, diagonal covariance", 15),
        ("LinUCB (alpha=0.5)", 15),
    ):
        if label in costs:
            us = costs[label]["mean_us"]
            checks.append((f"{label} <= {limit} us per decision: {us:.1f} us", us <= limit))
    return [f"- {'met' if ok else 'MISSED'}: {text}" for text, ok in checks]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="few replications (a smoke run)")
    parser.add_argument("--json", default=None, help="also write the figures here")
    parser.add_argument(
        "--regret-only", action="store_true", help="skip the cost per decision and propensities"
    )
    parser.add_argument("--cost-only", action="store_true", help="only the cost figures")
    parser.add_argument(
        "--paper-only", action="store_true", help="only the paper's contextual environment"
    )
    args = parser.parse_args(argv)
    ours_reps = 8 if args.quick else 100
    peer_reps = {"vw": 2, "lints": 1} if args.quick else {"vw": 20, "lints": 10}
    total = 1000 if args.quick else HORIZONS[-1]
    report: dict[str, Any] = {}
    costs: dict[str, dict[str, float]] = {}
    propensities: dict[str, dict[str, float]] = {}
    if not args.regret_only:
        print("cost per decision ...", file=sys.stderr)
        costs = per_decision(episodes=1 if args.quick else 6)
        propensities = propensity_cost()
    if args.cost_only:
        print("\n### select + update per decision (CPU us)\n")
        print("| policy | mean | p99 |")
        print("|---|---|---|")
        for label, row in costs.items():
            print(f"| {label} | {row['mean_us']:.1f} | {row['p99_us']:.1f} |")
    for name, env in (
        ()
        if args.cost_only
        else (
            ('paper_contextual_environment("R_u")', paper_contextual_environment("R_u")),
            *(
                ()
                if args.paper_only
                else (("strong planted arm x context effects", planted_environment()),)
            ),
        )
    ):
        print(f"{name} ...", file=sys.stderr)
        results = ours(env, ours_reps, total, seed=2026)
        results.update(peers(env, peer_reps, total, seed=7))
        report[name] = results
        print(f"\n### {name}\n")
        print(table(results, costs))
        if not args.quick:
            print()
            print("\n".join(targets(results, costs)))
    print("\n### propensities() per call\n")
    print("| policy | mean CPU us | p99 CPU us | largest error (bound or standard error) |")
    print("|---|---|---|---|")
    for label, row in propensities.items():
        print(f"| {label} | {row['mean_us']:.0f} | {row['p99_us']:.0f} | {row['max_se']:.4f} |")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            json.dump(
                {"regret": report, "cost": costs, "propensities": propensities}, stream, indent=1
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
