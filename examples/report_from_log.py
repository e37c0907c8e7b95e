"""Turn a deployment log into the study report: Table 2, posteriors, GLMs, off-policy estimates.

A robot's ledger is the log. Here a small one is made first (simulated visitors rating a
cold-started Thompson sampler, about 1 in 6 walking away unrated); point LOG at your own.

    python examples/report_from_log.py [LOG] [--out report/]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from speechbandit import NO_REWARD, SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.analysis import read_interactions, write_report

RATES = {"SC": 0.40, "SD": 0.45, "NC": 0.55, "ND": 0.65, "FC": 0.50, "FD": 0.35}


def make_log(path: Path, visitors: int = 240, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=seed), pulls_per_arm=5, seed=seed)
    with Learner.open(path, policy, learn_from="R_u") as learner:
        for _ in range(visitors):
            decision = learner.decide(context={"crowd": bool(rng.random() < 0.3)})
            rated = rng.random() < 5 / 6
            success = rng.random() < RATES[decision.arm.name]
            learner.reward(decision.id, float(success) if rated else NO_REWARD, signal="R_u")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("log", nargs="?", type=Path, help="a ledger (.db, .jsonl) or a CSV")
    parser.add_argument("--out", type=Path, default=Path("report"))
    args = parser.parse_args()
    log = args.log
    if log is None:
        log = args.out.with_name(args.out.name + "-deployment.db")
        log.unlink(missing_ok=True)
        make_log(log)
        print(f"made a deployment log: {log}")
    report = write_report(read_interactions(log), args.out, n_bootstrap=200)
    for path in report.files:
        print(f"wrote {path}")
    for note in report.notes:
        print(f"note: {note}")


if __name__ == "__main__":
    main()
