"""Render docs/perception-frame.png: a composed scene and what PeopleDetector and SceneContext see.

.venv/bin/python scripts/perception-frame.py    (in the clone; extras camera and test)
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402
from tests.scenes import SCENES, scene  # noqa: E402

from speechbandit.perception import PeopleDetector, Person, SceneContext  # noqa: E402

WIDTH, HEIGHT = 480, 360
SCALE = WIDTH / 640


def draw(image: np.ndarray, person: Person, colour: tuple[int, int, int], label: str) -> None:
    x, y, w, h = (int(round(v * SCALE)) for v in person.box)
    cv2.rectangle(image, (x, y), (x + w, y + h), colour, 2)
    (tw, th), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.42, 1)
    tx = min(max(0, x), WIDTH - tw - 2)
    ty = y - 5 if y > 18 else y + h + 14
    cv2.rectangle(image, (tx - 1, ty - th - 3), (tx + tw + 1, ty + 3), (0, 0, 0), -1)
    cv2.putText(image, label, (tx, ty), cv2.FONT_HERSHEY_SIMPLEX, 0.42, colour, 1, cv2.LINE_AA)


def main() -> None:
    people, _ = SCENES["visitor with bystanders"]
    frame = scene(people)
    seen = SceneContext(PeopleDetector()).scene(frame)
    image = np.ascontiguousarray(cv2.resize(frame, (WIDTH, HEIGHT), interpolation=cv2.INTER_AREA))
    assert seen.visitor is not None
    draw(image, seen.visitor, (60, 220, 60), f"visitor {seen.visitor.distance:.1f} m")
    for person in seen.companions:
        draw(image, person, (0, 170, 255), f"group {person.distance:.1f} m")
    for person in seen.bystanders:
        draw(image, person, (255, 170, 0), f"bystander {person.distance:.1f} m")
    context = seen.context
    cv2.rectangle(image, (0, HEIGHT - 26), (WIDTH, HEIGHT), (0, 0, 0), -1)
    caption = (
        f"SceneContext: group={context['group']}, crowd={context['crowd']}   (near 1.5 m, far 5 m)"
    )
    cv2.putText(
        image, caption, (8, HEIGHT - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1,
        cv2.LINE_AA,
    )  # fmt: skip
    out = ROOT / "docs" / "perception-frame.png"
    Image.fromarray(image).quantize(colors=128, method=Image.Quantize.MEDIANCUT).save(
        out, optimize=True
    )
    print(f"{out}: {context}")


if __name__ == "__main__":
    main()
