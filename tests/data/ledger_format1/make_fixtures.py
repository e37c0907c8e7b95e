"""Write the ledger-format-1 fixtures (speechbandit 0.2, commit 45a65e8) and their continuation.

Run with that release's ``src`` first on the path (``PYTHONPATH=<0.2>/src``)::

    PYTHONPATH=/path/to/0.2/src python tests/data/ledger_format1/make_fixtures.py

Each store holds 70 decisions (a checkpoint at the 64th, so opening replays
a tail), most rewarded, some rated, a few pending. ``continuation.json``
holds what 0.2 itself did when it reopened a copy of each store and made ten
more decisions: tests/test_ledger_integrity.py upgrades the stores and checks
that today's learner does the same.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling

HERE = Path(__file__).parent
START = 1_750_000_000.0


class Clock:
    def __init__(self, start: float) -> None:
        self.now = start

    def __call__(self) -> float:
        self.now += 7.0
        return self.now


def policy(kind: str) -> ThompsonSampling | ColdStart:
    if kind == "thompson":
        return ThompsonSampling(SPEECH_ARMS, seed=11)
    return ColdStart(ThompsonSampling(SPEECH_ARMS, seed=12), pulls_per_arm=5, seed=13)


def write(path: Path, kind: str) -> None:
    clock = Clock(START)
    with Learner.open(path, policy(kind), clock=clock, robot_id="fixture") as learner:
        for visitor in range(70):
            decision = learner.decide({"visitor": visitor})
            if visitor % 10 != 9 or visitor < 60:
                learner.reward(decision.id, float((visitor * 7) % 3 == 0), source="observers")
            if visitor % 4 == 0:
                learner.reward(decision.id, visitor % 7 + 1, signal="rating")


def continuation(path: Path) -> dict[str, object]:
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / path.name
        shutil.copyfile(path, copy)
        clock = Clock(START + 10_000.0)
        with Learner.open(copy, clock=clock, robot_id="fixture") as learner:
            seen: dict[str, object] = {
                "decisions": len(learner),
                "pending": learner.pending_ids(),
                "posteriors": {k: [b.alpha, b.beta] for k, b in learner.posteriors().items()},
                "state_at_open": learner.policy.to_dict(),
            }
            steps = []
            for visitor in range(10):
                decision = learner.decide({"visitor": 1000 + visitor})
                learner.reward(decision.id, float(visitor % 2))
                steps.append({"arm": decision.arm.name, "propensities": decision.propensities})
            seen["steps"] = steps
    return seen


def main() -> None:
    out = {}
    for kind in ("thompson", "coldstart"):
        for suffix in (".db", ".jsonl"):
            path = HERE / f"{kind}{suffix}"
            for leftover in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
                leftover.unlink(missing_ok=True)
            write(path, kind)
            out[path.name] = continuation(path)
    (HERE / "continuation.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    print("wrote", sorted(out), file=sys.stderr)


if __name__ == "__main__":
    main()
