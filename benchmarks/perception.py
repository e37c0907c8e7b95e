"""How fast the robot perceives: face detection, speech recognition, Japanese synthesis.

    pip install -e '.[camera,sphinx,ja,test]'
    python benchmarks/perception.py [--frames 40] [--repeats 3]

- detection at 640x480 on one core (``cv2.setNumThreads(1)``): speechbandit's
  ``PeopleDetector.detect`` and ``SceneContext.context`` beside a bare
  ``cv2.CascadeClassifier.detectMultiScale`` with the same parameters on the
  same frames (grayscale made beforehand, so the bare figure is the cascade
  alone); targets: >= 15 frames per second, overhead <= 1.2x;
- the recogniser's real-time factor (CPU seconds per second of speech):
  pocketsphinx with the persona's grammar and in dictation, on sentences
  spoken by espeak-ng;
- Japanese synthesis (Open JTalk) CPU seconds per second of audio.

Times are CPU time of this process (``time.process_time``), the best of
``--repeats``, so other processes on a shared machine disturb them less than
wall-clock time; wall-clock frames per second are printed beside them.
The frames are the test suite's composed scenes (tests/scenes.py).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import row  # noqa: E402


def _best(repeats: int, work: Callable[[], None]) -> tuple[float, float]:
    """The smallest (CPU seconds, wall seconds) of ``repeats`` runs of ``work``."""
    best_cpu, best_wall = float("inf"), float("inf")
    for _ in range(repeats):
        cpu, wall = time.process_time(), time.perf_counter()
        work()
        best_cpu = min(best_cpu, time.process_time() - cpu)
        best_wall = min(best_wall, time.perf_counter() - wall)
    return best_cpu, best_wall


def detection(frames: int, repeats: int) -> list[dict[str, Any]]:
    import cv2
    from tests.scenes import SCENES, scene

    from speechbandit.perception import PeopleDetector, SceneContext

    cv2.setNumThreads(1)
    composed = [scene(people) for people, _ in SCENES.values()]
    batch = [composed[i % len(composed)] for i in range(frames)]
    gray = [cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY) for frame in batch]
    detector = PeopleDetector()
    context = SceneContext(detector)
    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")

    def bare() -> None:
        for image in gray:
            cascade.detectMultiScale(image, scaleFactor=1.2, minNeighbors=4, minSize=(30, 30))

    def ours() -> None:
        for frame in batch:
            detector.detect(frame)

    def scenes() -> None:
        for frame in batch:
            context.context(frame)

    bare_cpu, bare_wall = _best(repeats, bare)
    ours_cpu, ours_wall = _best(repeats, ours)
    scene_cpu, _ = _best(repeats, scenes)
    fps = frames / ours_cpu
    overhead = ours_cpu / bare_cpu
    return [
        row("perception", "bare detectMultiScale, 640x480", frames / bare_cpu, "fps (CPU)",
            note=f"wall {frames / bare_wall:.1f} fps"),
        row("perception", "PeopleDetector.detect, 640x480", fps, "fps (CPU)",
            target=">= 15", met=fps >= 15, note=f"wall {frames / ours_wall:.1f} fps"),
        row("perception", "detect / bare detectMultiScale", overhead, "x",
            target="<= 1.2", met=overhead <= 1.2, note="RGB->gray and the distances included"),
        row("perception", "SceneContext.context, 640x480", frames / scene_cpu, "fps (CPU)"),
    ]  # fmt: skip


def recognition(repeats: int) -> list[dict[str, Any]]:
    from speechbandit.adapters.espeak import EspeakTTS
    from speechbandit.adapters.stt import SphinxRecognizer
    from speechbandit.robot import SOTA_PERSONA

    voice = EspeakTTS("en-us")
    sentences = [
        "Where is the bookshop?",
        "How do I get to the food court?",
        "Hello robot",
        "Thank you very much",
        "Where are the toilets?",
        "Good morning",
    ]
    audio = [voice.synthesize(text) for text in sentences]
    seconds = sum(a.duration for a in audio)
    rows = []
    for label, recognizer in (
        ("grammar of the persona", SphinxRecognizer.for_persona(SOTA_PERSONA)),
        ("dictation", SphinxRecognizer()),
    ):
        recognizer.transcribe(audio[0])  # warm up
        cpu, _ = _best(repeats, lambda r=recognizer: [r.transcribe(a) for a in audio] and None)
        rows.append(
            row("perception", f"pocketsphinx, {label}", cpu / seconds, "x real time",
                note=f"{seconds:.1f} s of espeak-ng speech")
        )  # fmt: skip
    return rows


def japanese(repeats: int) -> list[dict[str, Any]]:
    from speechbandit.adapters.openjtalk import OpenJTalkTTS

    tts = OpenJTalkTTS()
    sentences = [
        "こんにちは！何かお探しですか？",
        "本屋は二階にあります。左のエスカレーターで上がって、右に曲がってください。",
        "トイレは一階のカフェの奥にあります。",
    ]
    tts.synthesize(sentences[0])  # the dictionary loads on first use
    made: list[float] = []

    def speak() -> None:
        made.clear()
        made.extend(tts.synthesize(text, speaking_rate=1.2).duration for text in sentences)

    cpu, _ = _best(repeats, speak)
    return [
        row("perception", "Open JTalk synthesis", cpu / sum(made), "s per s of audio",
            note=f"{sum(made):.1f} s of speech at rate 1.2")
    ]  # fmt: skip


def run(frames: int = 40, repeats: int = 3) -> list[dict[str, Any]]:
    """Every row of this benchmark."""
    return [*detection(frames, repeats), *recognition(repeats), *japanese(repeats)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = parser.parse_args()
    rows = run(args.frames, args.repeats)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        met = "" if r["met"] is None else ("  met" if r["met"] else "  MISSED")
        target = f"  (target {r['target']})" if r["target"] else ""
        print(f"{r['name']:<42} {r['value']:>9.3f} {r['unit']}{target}{met}  {r['note']}")


if __name__ == "__main__":
    main()
