"""A text robot that is not a Sota: it prints what it says, reads the visitor's words from stdin,
learns how to speak from 1-7 ratings, and resumes from its ledger when started again.

    python examples/text_robot.py [ledger.db]   # a visitor speaks first; a digit 1-7 rates
"""

import sys

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.robot import Robot, RobotTurn


def voice(turn: RobotTurn) -> None:  # a robot's own speech stack plugs in here
    print(f"robot ({turn.rate}, {turn.verbosity}): {turn.text}", flush=True)


store = sys.argv[1] if len(sys.argv) > 1 else "text-robot.db"
policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=1, seed=2)
with Learner.open(store, policy) as learner, Robot(learner, voice=voice) as robot:
    print(f"{len(learner)} visitors so far", flush=True)
    lines = iter(sys.stdin.readline, "")
    for line in lines:  # each visitor starts by speaking; a blank line or a rating ends the talk
        with robot.begin() as encounter:
            encounter.greet()
            while line.strip() and not line.strip().isdigit():
                encounter.hear(line)
                line = next(lines, "")
        if line.strip().isdigit():
            print(f"learnt R_u={robot.rate(encounter.decision_id, int(line))}", flush=True)
