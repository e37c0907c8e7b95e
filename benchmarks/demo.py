"""How long `speechbandit demo` takes, and where the time goes.

    python benchmarks/demo.py [--visitors 480]

Runs the demo for each reward: the loop alone (no speech, no report), with
the default speech (the first 12 encounters), and with the report; and the
loop's parts on their own: durable decide + 4 rewards per encounter (SQLite),
a turn's pose + gestures over the emulator's pty, one espeak-ng synthesis.
Prints one table; writes nothing but temporary files.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.demo import run_demo


def _parts(directory: Path) -> list[tuple[str, float, str]]:
    from speechbandit.adapters.espeak import EspeakTTS
    from speechbandit.adapters.sota import SotaDriver, SotaEmulator

    rows = []
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=5, seed=2)
    with Learner.open(directory / "parts.db", policy) as learner:
        start = time.perf_counter()
        for _ in range(200):
            decision = learner.decide({"crowd": "no"})
            for signal, value in (("R_c", 0.0), ("R_t", 1.0), ("rating", 6.0), ("R_u", 1.0)):
                learner.reward(decision.id, value, signal=signal)
        rows.append(("ledger: decide + 4 rewards", (time.perf_counter() - start) / 200, "ms"))
    with SotaEmulator.on_pty() as emulator, SotaDriver.open(emulator.port) as driver:
        start = time.perf_counter()
        for _ in range(200):
            driver.pose(duration_ms=300, HEAD_Y=0, HEAD_P=-5)
            driver.say_gestures("The toilets are on your left, thank you!")
        rows.append(("robot: pose + gestures of a turn", (time.perf_counter() - start) / 200, "ms"))
    if shutil.which("espeak-ng"):
        with EspeakTTS() as tts:
            start = time.perf_counter()
            for _ in range(20):
                tts.synthesize(
                    "The toilets are on the 1st floor, past the cafe.", speaking_rate=1.2
                )
            rows.append(("espeak-ng: one turn", (time.perf_counter() - start) / 20, "ms"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visitors", type=int, default=480)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        rows = _parts(root)
        for reward in ("R_u", "R_c", "R_t"):
            for label, options in (
                ("loop only", {"audio_encounters": 0, "report": False}),
                ("+ speech (12 encounters)", {"report": False}),
                ("+ report", {}),
            ):
                start = time.perf_counter()
                run_demo(root / reward, reward=reward, visitors=args.visitors, seed=1, **options)
                rows.append((f"demo {reward}, {label}", time.perf_counter() - start, "s"))
    for name, value, unit in rows:
        shown = value * 1000 if unit == "ms" else value
        print(f"{name:<40} {shown:8.2f} {unit}")


if __name__ == "__main__":
    main()
