"""One robot of a fleet, as its own process: decide, reward late or never, then catch up.

    python tests/fleet_robot.py URL FLEET ROBOT STORE DECISIONS SEED [PAUSE]

It resumes STORE if it exists and goes on until the store holds DECISIONS
decisions; rewards come 0-4 decisions late and one in five never comes. Each
acknowledged reward is printed as ``ack ID VALUE``; at the end it publishes
everything and prints ``done``.
"""

from __future__ import annotations

import sys
import time
import zlib
from pathlib import Path

import numpy as np

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling


def missing(decision_id: str) -> bool:
    """One decision in five never gets its reward (the visitor walked away)."""
    return zlib.crc32(decision_id.encode()) % 5 == 0


def main() -> int:
    url, fleet, robot, store, total, seed = sys.argv[1:7]
    pause = float(sys.argv[7]) if len(sys.argv) > 7 else 0.0
    rng = np.random.default_rng([int(seed), len(sys.argv)])
    shared = ThompsonSampling(SPEECH_ARMS, forgetting=0.98, seed=int(seed))
    policy = ColdStart(shared, pulls_per_arm=1, seed=int(seed))
    rates = dict(zip([a.name for a in SPEECH_ARMS], [0.2, 0.3, 0.7, 0.6, 0.1, 0.4], strict=True))
    with Learner.open(Path(store), policy, fleet=url, fleet_name=fleet, robot_id=robot) as learner:
        waiting = [d for d in learner.pending_ids() if not missing(d)]
        while len(learner) < int(total) or waiting:
            if len(learner) < int(total):
                decision = learner.decide()
                if not missing(decision.id):
                    waiting.append(decision.id)
            late = [d for d in waiting if rng.random() < 0.4 or len(learner) >= int(total)]
            for decision_id in late:
                waiting.remove(decision_id)
                arm = learner.decision(decision_id).arm.name
                value = float(rng.random() < rates[arm])
                learner.reward(decision_id, value)
                print(f"ack {decision_id} {value}", flush=True)
            if pause:
                time.sleep(pause)
        sync = learner._attached[0]
        while not sync.wait(timeout=5.0):
            pass
    print("done", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
