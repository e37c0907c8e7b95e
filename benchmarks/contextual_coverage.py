"""Coverage of LogisticThompson's 95 % intervals on planted GLMs (issue 28, item 1).

    python benchmarks/contextual_coverage.py [--quick] [--json FILE]

Each replication plants a GLM of the paper's form (``arm + context +
arm:context`` on :data:`~speechbandit.context.PAPER_CONTEXT`: intercepts
around the field study's rates, main effects N(0, 0.5^2), arm x context
effects N(0, 0.5^2)), lets the policy learn from its own choices for 10,000
visitors (contexts uniform over the 32 kinds of visitor), and reads, at 3,000
and 10,000 visitors, whether ``posterior(arm, context, level=0.95)`` covers the
planted success probability of every arm in every kind of visitor (192
intervals a replication). Prints the share covered per covariance, with a
standard error across replications, and the mean distance of the posterior
mean log-odds from the planted log-odds.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from typing import Any

import numpy as np

from speechbandit import SPEECH_ARMS, LogisticThompson
from speechbandit.context import PAPER_CONTEXT

NAMES = [arm.name for arm in SPEECH_ARMS]
KINDS = [
    dict(zip(PAPER_CONTEXT.names, levels, strict=True))
    for levels in itertools.product(*(PAPER_CONTEXT.levels(n) for n in PAPER_CONTEXT.names))
]
ROWS = np.array([PAPER_CONTEXT.encode(kind) for kind in KINDS])  # (32, d)


def planted(rng: np.random.Generator) -> np.ndarray:
    """Planted log-odds, shape (32 kinds, 6 arms)."""
    d = ROWS.shape[1]
    shared = np.concatenate([[-1.2], rng.normal(0.0, 0.5, d - 1)])
    own = np.concatenate(
        [rng.normal(0.0, 0.4, (len(NAMES), 1)), rng.normal(0.0, 0.5, (len(NAMES), d - 1))], axis=1
    )
    logits: np.ndarray = ROWS @ (shared[:, None] + own.T)
    return logits


def coverage(policy: LogisticThompson, logits: np.ndarray) -> tuple[float, float]:
    covered, distance = 0, 0.0
    truth = 1.0 / (1.0 + np.exp(-logits))
    for k, kind in enumerate(KINDS):
        for a, name in enumerate(NAMES):
            p = policy.posterior(name, kind)
            covered += p.low <= truth[k, a] <= p.high
            distance += abs(p.logit_mean - logits[k, a])
    n = len(KINDS) * len(NAMES)
    return covered / n, distance / n


def replication(covariance: str, seed: int, horizons: tuple[int, ...]) -> list[tuple[float, float]]:
    rng = np.random.default_rng(seed)
    logits = planted(rng)
    truth = 1.0 / (1.0 + np.exp(-logits))
    policy = LogisticThompson(SPEECH_ARMS, covariance=covariance, seed=seed)  # type: ignore[arg-type]
    out = []
    for t in range(1, horizons[-1] + 1):
        k = int(rng.integers(len(KINDS)))
        arm = policy.select(KINDS[k])
        a = NAMES.index(arm.name)
        policy.update(arm, float(rng.random() < truth[k, a]), context=KINDS[k])
        if t in horizons:
            out.append(coverage(policy, logits))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="4 replications, 3,000 visitors")
    parser.add_argument("--replications", type=int, default=40)
    parser.add_argument("--json", default=None)
    args = parser.parse_args(argv)
    horizons = (3000,) if args.quick else (3000, 10_000)
    reps = 4 if args.quick else args.replications
    report: dict[str, Any] = {}
    print("| covariance | visitors | intervals covering the truth | mean abs log-odds error |")
    print("|---|---|---|---|")
    for covariance in ("full", "diagonal"):
        runs = np.array([replication(covariance, 1000 + r, horizons) for r in range(reps)])
        for h, horizon in enumerate(horizons):
            share, distance = runs[:, h, 0], runs[:, h, 1]
            se = share.std(ddof=1) / math.sqrt(reps)
            report[f"{covariance} {horizon}"] = {
                "coverage": float(share.mean()),
                "se": float(se),
                "distance": float(distance.mean()),
                "replications": reps,
            }
            print(
                f"| {covariance} | {horizon:,} | {share.mean():.3f} ± {se:.3f} "
                f"({reps} replications) | {distance.mean():.2f} |",
                flush=True,
            )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            json.dump(report, stream, indent=1)
    print(file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
