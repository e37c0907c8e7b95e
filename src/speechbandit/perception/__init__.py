"""Perception: the people in front of the robot, from a camera (extra ``camera``).

:class:`PeopleDetector` finds faces (and, if asked, profiles and bodies) in a
frame and estimates each person's distance; :class:`SceneContext` turns them
into the paper's ``group`` and ``crowd``; :class:`CameraListener` turns a
camera or a video into visitors' arrivals and departures for the robot's
loop, and :class:`CameraContext` answers the context when the robot asks.
Frames are never stored. See docs/perception.md.
"""

from .camera import Camera, CameraContext, CameraListener, FrameSource, frames
from .people import (
    BODY_HEIGHT,
    FACE_WIDTH,
    CameraError,
    PeopleDetector,
    Person,
    Scene,
    SceneContext,
    check_frame,
)

__all__ = [
    "BODY_HEIGHT",
    "FACE_WIDTH",
    "Camera",
    "CameraContext",
    "CameraError",
    "CameraListener",
    "FrameSource",
    "PeopleDetector",
    "Person",
    "Scene",
    "SceneContext",
    "check_frame",
    "frames",
]
