"""Camera scenes composed from scikit-image's public-domain photographs (the test extra).

The background is the rocket photograph (no faces in it); every person is
the astronaut's portrait (NASA, public domain), scaled so that the face box
the frontal cascade draws has the width a 0.16 m face has at the chosen
distance, with the default focal length (the frame's width).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

import numpy as np
import numpy.typing as npt

Frame = npt.NDArray[np.uint8]

#: The face box the frontal cascade draws on ``skimage.data.astronaut()`` (x, y, w, h).
ASTRONAUT_FACE = (177, 66, 95, 95)
# The portrait cut around it: the face box widened by 45 % on each side.
_MARGIN = 0.45


@cache
def _sources() -> tuple[Frame, Frame]:
    import skimage.data

    return skimage.data.astronaut(), skimage.data.rocket()


def background(width: int = 640, height: int = 480) -> Frame:
    """The empty scene: the rocket photograph at ``width`` x ``height``."""
    import cv2

    return np.ascontiguousarray(cv2.resize(_sources()[1], (width, height)))


def _portrait() -> tuple[Frame, tuple[float, float, float]]:
    """The cut portrait, and where the face box's centre and width fall in it."""
    astronaut = _sources()[0]
    x, y, w, h = ASTRONAUT_FACE
    m = int(w * _MARGIN)
    top, left = max(0, y - m), max(0, x - m)
    cut = astronaut[top : y + h + m, left : x + w + m]
    return cut, (x + w / 2 - left, y + h / 2 - top, float(w))


def place(
    frame: Frame, distance: float, lateral: float = 0.0, *, focal: float | None = None
) -> Frame:
    """``frame`` with a person ``distance`` metres away, ``lateral`` metres right of centre."""
    import cv2

    out = frame.copy()
    height, width = out.shape[:2]
    f = float(width) if focal is None else focal
    portrait, (cx, cy, face) = _portrait()
    scale = f * 0.16 / distance / face
    scaled = cv2.resize(portrait, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    centre_x = width / 2 + lateral * f / distance
    centre_y = height * 0.42
    x0, y0 = int(round(centre_x - cx * scale)), int(round(centre_y - cy * scale))
    sh, sw = scaled.shape[:2]
    fx0, fy0 = max(0, x0), max(0, y0)
    fx1, fy1 = min(width, x0 + sw), min(height, y0 + sh)
    if fx1 <= fx0 or fy1 <= fy0:
        return out  # out of view
    out[fy0:fy1, fx0:fx1] = scaled[fy0 - y0 : fy1 - y0, fx0 - x0 : fx1 - x0]
    return out


def scene(
    people: Sequence[tuple[float, float]] = (), *, width: int = 640, height: int = 480
) -> Frame:
    """A frame with a person at each (distance, lateral), the farthest drawn first."""
    frame = background(width, height)
    for distance, lateral in sorted(people, key=lambda p: -p[0]):
        frame = place(frame, distance, lateral)
    return frame


#: The composed scenes of the tests: (people as (distance, lateral)), what SceneContext says.
SCENES = {
    "empty": ((), {}),
    "one visitor": (((1.0, 0.0),), {"group": "single", "crowd": "no"}),
    "group of two": (((1.0, -0.3), (1.2, 0.35)), {"group": "group", "crowd": "no"}),
    "visitor with bystanders": (
        ((1.0, 0.0), (3.0, -1.2), (2.6, 1.0)),
        {"group": "single", "crowd": "yes"},
    ),
}


def small_frames(width: int = 320, height: int = 240) -> dict[str, Frame]:
    """The frames of the video tests: e(mpty), v(isitor at 1 m), g(roup of two)."""
    return {
        "e": scene(width=width, height=height),
        "v": scene([(1.0, 0.0)], width=width, height=height),
        "g": scene([(1.0, -0.3), (1.2, 0.35)], width=width, height=height),
    }


def write_video(path: object, frames: dict[str, Frame], script: str, fps: float = 5.0) -> None:
    """A Motion-JPEG AVI, one frame per letter of ``script`` (keys of ``frames``)."""
    import cv2

    height, width = next(iter(frames.values())).shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    assert writer.isOpened()
    for letter in script:
        writer.write(cv2.cvtColor(frames[letter], cv2.COLOR_RGB2BGR))
    writer.release()
