"""People in a camera frame: :class:`PeopleDetector` finds them, :class:`SceneContext` codes them.

A frame is an RGB ``uint8`` array of shape (height, width, 3). The detector
runs OpenCV's Haar cascade for frontal faces (and, if asked, profile faces and
HOG full bodies), and estimates each person's distance with the pinhole model:
``distance = focal_length * face_width / box_width`` (``face_width`` 0.16 m; the
focal length in pixels defaults to the frame's width, a lens of about 53
degrees, and :meth:`PeopleDetector.calibrated` measures it from one frame of a
person at a known distance).

Limits: a frontal-face cascade sees faces turned less than about 30 degrees
from the camera, lit well enough, at least ``min_face`` (30) pixels wide (about
3.4 m at a 640-pixel frame with the default focal length); someone facing away is not
seen unless ``bodies=True`` (HOG, upright people at least 128 pixels tall,
and several times slower). Distances are as good as the calibration: a child's
face is narrower and reads farther away.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, Final, Literal

import attrs
import numpy as np
import numpy.typing as npt

from .._extras import require
from ..checks import check_flag, number
from ..errors import AdapterError, InvalidArgumentError

__all__ = [
    "BODY_HEIGHT",
    "FACE_WIDTH",
    "CameraError",
    "PeopleDetector",
    "Person",
    "Scene",
    "SceneContext",
    "check_frame",
]

#: The width of an adult's face box as the frontal-face cascade draws it, in metres.
FACE_WIDTH: Final = 0.16
#: The height of a standing adult, in metres (the distance of a HOG body box).
BODY_HEIGHT: Final = 1.7

Frame = npt.NDArray[np.uint8]
Box = tuple[int, int, int, int]

_POSITIVE = number(low=0.0, low_open=True, high=1e6)
_METRES = number(low=0.0, low_open=True, high=1000.0)


class CameraError(AdapterError):
    """The camera or video cannot be opened or read, or OpenCV lacks its cascades."""


def check_frame(frame: object) -> Frame:
    """``frame`` if it is an RGB ``uint8`` array of shape (H, W, 3), else InvalidArgumentError."""
    if (
        not isinstance(frame, np.ndarray)
        or frame.dtype != np.uint8
        or frame.ndim != 3
        or frame.shape[2] != 3
        or frame.shape[0] < 1
        or frame.shape[1] < 1
    ):
        shown = (
            f"an array of shape {frame.shape} and dtype {frame.dtype}"
            if isinstance(frame, np.ndarray)
            else type(frame).__name__
        )
        raise InvalidArgumentError(
            f"a frame must be an RGB uint8 array of shape (height, width, 3), got {shown}"
        )
    return frame


def cv2_module() -> Any:
    """OpenCV (extra ``camera``), or MissingExtraError naming it."""
    cv2 = require("cv2", "camera")
    return cv2


@attrs.frozen
class Person:
    """One person the detector found.

    ``box`` is (x, y, width, height) in pixels; ``distance`` the estimated
    distance from the camera in metres; ``lateral`` how far right of the
    camera's axis they stand, in metres (left is negative); ``kind`` what was
    seen: ``"face"`` (frontal or profile) or ``"body"``.
    """

    box: Box
    distance: float
    lateral: float
    kind: Literal["face", "body"]

    @property
    def center(self) -> tuple[float, float]:
        """The box's centre, in pixels."""
        x, y, w, h = self.box
        return (x + w / 2, y + h / 2)

    def separation(self, other: Person) -> float:
        """The distance between the two people on the floor, in metres."""
        return math.hypot(self.distance - other.distance, self.lateral - other.lateral)


def _inside(point: tuple[float, float], box: Box) -> bool:
    x, y, w, h = box
    return x <= point[0] <= x + w and y <= point[1] <= y + h


class PeopleDetector:
    """Finds the people in a frame (frontal faces; profiles and bodies if asked).

    Parameters
    ----------
    focal_length : float, optional
        The camera's focal length in pixels; None: the frame's width.
    face_width : float
        The width of a face box at 1 m is ``focal_length * face_width`` pixels.
    profiles : bool
        Also look for faces in profile (both sides); about twice the time.
    bodies : bool
        Also look for whole upright bodies with OpenCV's HOG people detector
        (someone with their back turned); several times slower. A body
        holding a detected face is the same person.
    scale_factor, min_neighbors, min_face
        The cascade's ``detectMultiScale`` parameters: the scale step between
        searched sizes, the overlapping hits a face needs, and the smallest
        face box searched, in pixels (30: the cascade is much slower on the
        smallest sizes, and unreliable on them; 24, its own window, reaches
        farther).

    Examples
    --------
    >>> import numpy as np
    >>> PeopleDetector().detect(np.zeros((240, 320, 3), np.uint8))
    []
    """

    def __init__(
        self,
        *,
        focal_length: float | None = None,
        face_width: float = FACE_WIDTH,
        profiles: bool = False,
        bodies: bool = False,
        scale_factor: float = 1.2,
        min_neighbors: int = 4,
        min_face: int = 30,
    ) -> None:
        self.focal_length = (
            None if focal_length is None else float(_POSITIVE("focal_length", focal_length))
        )
        self.face_width = float(_METRES("face_width", face_width))
        self.profiles = check_flag("profiles", profiles)
        self.bodies = check_flag("bodies", bodies)
        self.scale_factor = float(number(low=1.01, high=2.0)("scale_factor", scale_factor))
        self.min_neighbors = int(
            number(integer=True, low=0, high=100)("min_neighbors", min_neighbors)
        )
        self.min_face = int(number(integer=True, low=8, high=10000)("min_face", min_face))
        cv2 = cv2_module()
        self._cv2 = cv2
        self._frontal = self._cascade("haarcascade_frontalface_default.xml")
        self._profile = self._cascade("haarcascade_profileface.xml") if self.profiles else None
        self._hog: Any = None
        if self.bodies:
            self._hog = cv2.HOGDescriptor()
            self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def _cascade(self, name: str) -> Any:
        cv2 = self._cv2
        folder = getattr(getattr(cv2, "data", None), "haarcascades", None)
        if folder is None:
            raise CameraError(
                "this OpenCV has no Haar cascades (cv2.data): install opencv-python-headless 4.x "
                "(the extra 'camera'); the 5.x wheels do not ship them"
            )
        cascade = cv2.CascadeClassifier(str(folder) + name)
        if cascade.empty():
            raise CameraError(f"OpenCV cannot load its cascade {name} from {folder}")
        return cascade

    def __repr__(self) -> str:
        parts = [f"focal_length={self.focal_length!r}"]
        if self.profiles:
            parts.append("profiles=True")
        if self.bodies:
            parts.append("bodies=True")
        return f"PeopleDetector({', '.join(parts)})"

    def focal_length_for(self, frame: Frame) -> float:
        """The focal length used for ``frame``: the calibrated one, or the frame's width."""
        return self.focal_length if self.focal_length is not None else float(frame.shape[1])

    def calibrated(self, frame: Frame, distance: float) -> PeopleDetector:
        """A detector like this one whose focal length puts the face in ``frame`` at ``distance``.

        ``frame`` must show exactly one face (the person standing ``distance``
        metres from the camera).
        """
        distance = float(_METRES("distance", distance))
        faces = self._faces(self._gray(check_frame(frame)))
        if len(faces) != 1:
            raise InvalidArgumentError(
                f"calibration needs a frame with exactly one face, found {len(faces)}"
            )
        width = faces[0][2]
        return PeopleDetector(
            focal_length=width * distance / self.face_width,
            face_width=self.face_width,
            profiles=self.profiles,
            bodies=self.bodies,
            scale_factor=self.scale_factor,
            min_neighbors=self.min_neighbors,
            min_face=self.min_face,
        )

    def _gray(self, frame: Frame) -> Any:
        return self._cv2.cvtColor(frame, self._cv2.COLOR_RGB2GRAY)

    def _faces(self, gray: Any) -> list[Box]:
        found = self._frontal.detectMultiScale(
            gray,
            scaleFactor=self.scale_factor,
            minNeighbors=self.min_neighbors,
            minSize=(self.min_face, self.min_face),
        )
        boxes: list[Box] = [(int(x), int(y), int(w), int(h)) for x, y, w, h in found]
        if self._profile is not None:
            width = gray.shape[1]
            flipped = self._cv2.flip(gray, 1)
            for image, mirrored in ((gray, False), (flipped, True)):
                for x, y, w, h in self._profile.detectMultiScale(
                    image,
                    scaleFactor=self.scale_factor,
                    minNeighbors=self.min_neighbors,
                    minSize=(self.min_face, self.min_face),
                ):
                    box = (int(width - x - w) if mirrored else int(x), int(y), int(w), int(h))
                    centre = (box[0] + box[2] / 2, box[1] + box[3] / 2)
                    if not any(_inside(centre, b) for b in boxes):
                        boxes.append(box)
        return boxes

    def _person(self, box: Box, frame: Frame, kind: Literal["face", "body"]) -> Person:
        focal = self.focal_length_for(frame)
        x, _, w, h = box
        distance = focal * (self.face_width / w if kind == "face" else BODY_HEIGHT / h)
        lateral = (x + w / 2 - frame.shape[1] / 2) * distance / focal
        return Person(box, float(distance), float(lateral), kind)

    def detect(self, frame: Frame) -> list[Person]:
        """The people in ``frame``, nearest first."""
        frame = check_frame(frame)
        gray = self._gray(frame)
        people = [self._person(box, frame, "face") for box in self._faces(gray)]
        if self._hog is not None:
            bodies, _ = self._hog.detectMultiScale(gray, winStride=(8, 8), scale=1.1)
            for x, y, w, h in bodies:
                box = (int(x), int(y), int(w), int(h))
                if not any(_inside(p.center, box) for p in people if p.kind == "face"):
                    people.append(self._person(box, frame, "body"))
        people.sort(key=lambda p: p.distance)
        return people


@attrs.frozen
class Scene:
    """What one frame shows: the nearest visitor, their group and the crowd around."""

    #: Everyone detected, nearest first.
    people: tuple[Person, ...]
    #: The nearest person if they stand within ``near`` metres, else None.
    visitor: Person | None
    #: The others standing within ``near`` metres of the visitor.
    companions: tuple[Person, ...]
    #: The others within ``far`` metres of the camera who are not with the visitor.
    bystanders: tuple[Person, ...]

    @property
    def context(self) -> dict[str, str]:
        """``group`` and ``crowd`` in :data:`~speechbandit.context.PAPER_CONTEXT`'s levels.

        ``{}`` when nobody stands near.
        """
        if self.visitor is None:
            return {}
        return {
            "group": "group" if self.companions else "single",
            "crowd": "yes" if self.bystanders else "no",
        }


class SceneContext:
    """The paper's ``group`` and ``crowd`` from a frame.

    The visitor is the nearest person, if within ``near`` metres. ``group``
    is ``"group"`` when another person stands within ``near`` metres of the
    visitor (beside or just behind them), else ``"single"``; ``crowd`` is
    ``"yes"`` when anyone else stands within ``far`` metres of the camera (a
    bystander, between ``near`` and ``far`` as a rule), else ``"no"``.
    With no visitor the context is ``{}``.

    Parameters
    ----------
    detector : PeopleDetector, optional
        Default: ``PeopleDetector()``.
    near, far : float
        Metres (1.5 and 5.0).

    Examples
    --------
    >>> import numpy as np
    >>> SceneContext().context(np.zeros((240, 320, 3), np.uint8))
    {}
    """

    def __init__(
        self, detector: PeopleDetector | None = None, *, near: float = 1.5, far: float = 5.0
    ) -> None:
        if detector is not None and not isinstance(detector, PeopleDetector):
            if not callable(getattr(detector, "detect", None)):
                raise InvalidArgumentError(f"'detector' must have detect(frame), got {detector!r}")
        self.detector = PeopleDetector() if detector is None else detector
        self.near = float(_METRES("near", near))
        self.far = float(_METRES("far", far))
        if self.far <= self.near:
            raise InvalidArgumentError(f"'far' ({far}) must be greater than 'near' ({near})")

    def __repr__(self) -> str:
        return f"SceneContext({self.detector!r}, near={self.near:g}, far={self.far:g})"

    def scene(self, frame: Frame, people: Sequence[Person] | None = None) -> Scene:
        """The visitor, companions and bystanders in ``frame`` (or among ``people``)."""
        found = tuple(self.detector.detect(frame) if people is None else people)
        found = tuple(sorted(found, key=lambda p: p.distance))
        if not found or found[0].distance > self.near:
            return Scene(found, None, (), ())
        visitor, others = found[0], found[1:]
        companions = tuple(p for p in others if visitor.separation(p) <= self.near)
        bystanders = tuple(p for p in others if p not in companions and p.distance <= self.far)
        return Scene(found, visitor, companions, bystanders)

    def context(self, frame: Frame) -> dict[str, str]:
        """``{"group": ..., "crowd": ...}`` for ``frame``; ``{}`` with no visitor near."""
        return self.scene(frame).context
