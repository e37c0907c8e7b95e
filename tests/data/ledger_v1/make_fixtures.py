"""Make the first-release (speechbandit 0.1) ledger fixtures and the expected continuations.

Run with the first release on the path (not part of the test suite)::

    PYTHONPATH=/path/to/speechbandit-0.1/src python tests/data/ledger_v1/make_fixtures.py make
    PYTHONPATH=/path/to/speechbandit-0.1/src python tests/data/ledger_v1/make_fixtures.py continue

``make`` writes the stores (deterministic: a fake clock, fixed seeds);
``continue`` copies each, continues it with the first release's code exactly
as ``tests/test_ledger_legacy.py`` continues the upgraded store, and writes
what it saw to ``continuation.json``.
"""

import json
import shutil
import sys
import tempfile
from pathlib import Path

from speechbandit import NO_REWARD, SPEECH_ARMS, ColdStart, Learner, ThompsonSampling

HERE = Path(__file__).resolve().parent
STORES = ("thompson.db", "thompson.jsonl", "coldstart.db", "coldstart.jsonl")


class Clock:
    def __init__(self, start: float) -> None:
        self.now = start

    def __call__(self) -> float:
        self.now += 7.0
        return self.now


def make(name: str) -> None:
    path = HERE / name
    for stale in HERE.glob(name + "*"):
        stale.unlink()
    clock = Clock(1_700_000_000.0)
    if name.startswith("thompson"):
        policy = ThompsonSampling(SPEECH_ARMS, seed=1)
        options = {}
    else:
        policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=2, seed=3)
        options = {"reward_timeout": 60, "timeout_outcome": "failure"}
    learner = Learner.open(path, policy, clock=clock, robot_id="pepper-1", **options)
    ids = []
    for step in range(20 if name.startswith("thompson") else 24):
        decision = learner.decide({"visitors": step % 3})
        ids.append(decision.id)
        if step % 5 == 0:
            continue  # left pending (or, with a timeout, closed as a failure later)
        if step % 7 == 0:
            learner.reward(decision.id, NO_REWARD)
            continue
        learner.reward(decision.id, float(decision.arm.name in ("ND", "NC") or step % 3 == 0))
        learner.reward(decision.id, 1 + step % 7, signal="rating", source="tablet")
    learner.reward(ids[-2], 1.0, signal="R_c", source="observers")
    if name.startswith("coldstart"):
        clock.now += 30.0  # the last decisions stay pending past the timeout of nobody
    learner.close()
    for extra in HERE.glob(name + ".lock"):
        extra.unlink()


def continuation(name: str) -> dict:
    with tempfile.TemporaryDirectory() as folder:
        copy = Path(folder) / name
        shutil.copy(HERE / name, copy)
        clock = Clock(1_700_000_000.0 + 10_000.0)
        seen: dict = {}
        with Learner.open(copy, clock=clock) as learner:
            seen["pending"] = learner.pending_ids()
            seen["state_at_open"] = learner.policy.to_dict()["state"]
            seen["posteriors_before"] = {
                k: [b.alpha, b.beta] for k, b in learner.posteriors().items()
            }
            steps = []
            for step in range(12):
                decision = learner.decide({"visitors": step % 3})
                if step % 2 == 0:
                    learner.reward(decision.id, float(step % 4 == 0))
                steps.append(
                    {
                        "arm": decision.arm.name,
                        "propensities": decision.propensities,
                        "posteriors": {
                            k: [b.alpha, b.beta] for k, b in learner.posteriors().items()
                        },
                    }
                )
            seen["steps"] = steps
            seen["pending_after"] = len(learner.pending_ids())
        return seen


if __name__ == "__main__":
    if sys.argv[1] == "make":
        for store in STORES:
            make(store)
    else:
        result = {store: continuation(store) for store in STORES}
        (HERE / "continuation.json").write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
