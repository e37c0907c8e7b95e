"""Visitors from a camera: :class:`CameraListener` (arrivals, departures), :class:`CameraContext`.

A frame source is a camera index (``0``), a video file or stream URL (both
opened with ``cv2.VideoCapture``), or any iterable of ``(timestamp, frame)``
pairs, the timestamp in seconds on the source's own clock and the frame an
RGB ``uint8`` array. A file plays as fast as it decodes: its clock is the
video's, not the wall's.

Privacy: frames are looked at and dropped. Nothing here keeps a frame after
the next one arrives, writes one to disk, or passes one on; what leaves is the
context (``group``, ``crowd``) of the visitor.
"""

from __future__ import annotations

import collections
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..checks import number
from ..closable import Closable
from ..errors import InvalidArgumentError
from ..robot.listener import Arrival, Departure, EndOfInput, Event, Listener, Utterance
from .people import CameraError, Frame, PeopleDetector, SceneContext, check_frame, cv2_module

__all__ = ["Camera", "CameraContext", "CameraListener", "FrameSource", "frames"]

#: What :func:`frames` reads: a camera index, a video file or URL, or (timestamp, frame) pairs.
FrameSource = int | str | os.PathLike[str] | Iterable[tuple[float, Frame]]

_SECONDS = number(low=0.0, high=3600.0)


def _capture(source: int | str | os.PathLike[str]) -> Any:
    cv2 = cv2_module()
    target: int | str = source if isinstance(source, int) else os.fspath(source)
    if isinstance(target, str) and "://" not in target and not Path(target).exists():
        raise CameraError(f"no video file {target!r}")  # (a device such as /dev/video0 exists)
    capture = cv2.VideoCapture(target)
    if not capture.isOpened():
        capture.release()
        what = f"camera {target}" if isinstance(target, int) else f"video {target!r}"
        raise CameraError(f"OpenCV cannot open the {what}")
    return capture


def _read_capture(capture: Any, live: bool) -> Iterator[tuple[float, Frame]]:
    """Frames of an opened capture, as RGB, with the source's clock."""
    cv2 = cv2_module()
    fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
    if not fps > 0 or fps > 1000:
        fps = 30.0
    index = 0
    try:
        while True:
            ok, bgr = capture.read()
            if not ok or bgr is None:
                return
            if live:
                stamp = time.monotonic()
            else:
                # The decoder's position can lag or stay 0 on some containers: the frame count
                # over the declared rate is the video's clock.
                stamp = index / fps
            index += 1
            yield stamp, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    finally:
        capture.release()


def frames(source: FrameSource) -> Iterator[tuple[float, Frame]]:
    """``(timestamp, RGB frame)`` pairs from ``source`` (see the module's docstring)."""
    if isinstance(source, bool):
        raise InvalidArgumentError(f"a frame source cannot be {source!r}")
    if isinstance(source, int):
        if source < 0:
            raise InvalidArgumentError(f"a camera index must be >= 0, got {source}")
        return _read_capture(_capture(source), live=True)
    if isinstance(source, (str, os.PathLike)):
        return _read_capture(_capture(source), live=False)
    if isinstance(source, Iterable):
        return _checked_pairs(source)
    raise InvalidArgumentError(
        "a frame source is a camera index, a video file or URL, or (timestamp, frame) pairs; "
        f"got {type(source).__name__}"
    )


def _checked_pairs(source: Iterable[tuple[float, Frame]]) -> Iterator[tuple[float, Frame]]:
    last = -float("inf")
    for pair in source:
        if not isinstance(pair, tuple) or len(pair) != 2:
            raise InvalidArgumentError(
                f"a frame source yields (timestamp, frame) pairs, got {pair!r}"
            )
        stamp = float(number()("timestamp", pair[0]))
        if stamp < last:
            raise InvalidArgumentError(f"timestamps must not go back: {stamp} after {last}")
        last = stamp
        yield stamp, check_frame(pair[1])


class CameraListener(Closable):
    """A :class:`~speechbandit.robot.Listener` whose visitors come from a camera.

    It emits :class:`~speechbandit.robot.Arrival` (with the visitor's
    ``group`` and ``crowd``) once someone has stood within ``near`` metres
    for ``arrive_after`` seconds, :class:`~speechbandit.robot.Departure` once
    nobody has been near for ``leave_after`` seconds, and
    :class:`~speechbandit.robot.EndOfInput` at the end of a file (after the
    departure of a visitor still there). A face missed for a few frames is no
    departure, and a spurious face for a frame or two is no arrival. The
    arrival's context is the one most frames of the arrival showed.

    Parameters
    ----------
    source : camera index, video file or URL, or iterable of (timestamp, frame)
        See :func:`frames`.
    detector : PeopleDetector, optional
        Default: ``PeopleDetector()``.
    speech : Listener, optional
        A speech listener (:class:`~speechbandit.adapters.stt.MicrophoneListener`)
        whose utterances are passed on while a visitor is there; words heard
        with nobody near are dropped (a listener whose ``live`` is False, a
        recording, is instead not read until someone comes). Its own end of
        input ends nothing (the camera does).
    arrive_after, leave_after : float
        Seconds on the source's clock.
    near, far : float
        :class:`SceneContext`'s distances, in metres.

    Examples
    --------
    >>> import numpy as np
    >>> empty = np.zeros((120, 160, 3), np.uint8)
    >>> listener = CameraListener([(t / 10, empty) for t in range(5)])
    >>> listener.listen(1.0)
    EndOfInput()
    """

    def __init__(
        self,
        source: FrameSource,
        *,
        detector: PeopleDetector | None = None,
        speech: Listener | None = None,
        arrive_after: float = 0.5,
        leave_after: float = 2.0,
        near: float = 1.5,
        far: float = 5.0,
    ) -> None:
        if speech is not None and not isinstance(speech, Listener):
            raise InvalidArgumentError(f"'speech' must be a Listener, got {speech!r}")
        self.arrive_after = float(_SECONDS("arrive_after", arrive_after))
        self.leave_after = float(
            number(low=0.0, low_open=True, high=3600.0)("leave_after", leave_after)
        )
        self.scene = SceneContext(detector, near=near, far=far)
        self.speech = speech
        self._frames = frames(source)
        self._present = False
        self._first_near: float | None = None
        self._last_near = -float("inf")
        self._seen: collections.Counter[tuple[tuple[str, str], ...]] = collections.Counter()
        self._pending: list[Event] = []
        self._ended = False
        self._closed = False
        #: How many frames were looked at (none of them is kept).
        self.frames_seen = 0
        #: Utterances dropped because nobody stood near.
        self.unheard = 0
        #: The source's clock at the last frame.
        self.clock = 0.0
        #: The last frame's context (``{}``: nobody near), for :class:`CameraContext`.
        self.last_context: dict[str, str] = {}

    def __repr__(self) -> str:
        return f"CameraListener({self.frames_seen} frames, present={self._present})"

    @property
    def present(self) -> bool:
        """Whether a visitor is there now (between an Arrival and its Departure)."""
        return self._present

    def _step(self, stamp: float, frame: Frame) -> Event | None:
        scene = self.scene.scene(frame)
        del frame  # privacy: only the scene's counts and context outlive this line
        self.frames_seen += 1
        self.clock = stamp
        context = scene.context
        self.last_context = context
        if context:
            if self._first_near is None or stamp - self._last_near > self.arrive_after:
                self._first_near = stamp  # a new approach (the old one broke off)
                self._seen.clear()
            self._last_near = stamp
            if not self._present:
                self._seen[tuple(sorted(context.items()))] += 1
                if stamp - self._first_near >= self.arrive_after:
                    self._present = True
                    common = self._seen.most_common(1)[0][0]
                    self._seen.clear()
                    return Arrival(dict(common))
            return None
        if self._present and stamp - self._last_near >= self.leave_after:
            self._present = False
            self._first_near = None
            return Departure()
        return None

    def _speech_event(self) -> Event | None:
        if self.speech is None:
            return None
        if not self._present:
            # Words heard with nobody near are not a visitor's (the study's robot accepted
            # speech only from someone nearby): a live microphone's are dropped as they come;
            # a recording waits for its visitor.
            if getattr(self.speech, "live", True):
                if isinstance(self.speech.listen(0.0), Utterance):
                    self.unheard += 1
            return None
        event = self.speech.listen(0.0)
        return None if isinstance(event, EndOfInput) else event

    def listen(self, timeout: float | None) -> Event | None:
        """The next event; None when ``timeout`` wall-clock seconds passed without one."""
        if self._closed or self._ended:
            return EndOfInput()
        if self._pending:
            return self._pending.pop(0)
        deadline = None if timeout is None else time.monotonic() + max(0.0, float(timeout))
        while True:
            heard = self._speech_event()
            if heard is not None:
                return heard
            try:
                stamp, frame = next(self._frames)
            except StopIteration:
                self._ended = True
                if self._present:
                    self._present = False
                    self._pending.append(EndOfInput())
                    return Departure()
                return EndOfInput()
            except CameraError:
                raise
            except (OSError, RuntimeError) as exc:
                raise CameraError(f"the camera failed: {exc}") from exc
            event = self._step(stamp, frame)
            if event is not None:
                return event
            if deadline is not None and time.monotonic() >= deadline:
                return None

    def close(self) -> None:
        """Release the camera (and the speech listener); idempotent."""
        if self._closed:
            return
        self._closed = True
        close = getattr(self._frames, "close", None)
        if callable(close):
            close()
        if self.speech is not None:
            self.speech.close()


class Camera(Closable):
    """The latest frame of a live source, read continuously in a thread.

    A camera buffers frames; reading one only when asked would give an old
    one. This reader keeps only the newest frame (and drops it on
    :meth:`close`).

    Parameters
    ----------
    source : camera index, video URL or file, or iterable of (timestamp, frame)
    """

    def __init__(self, source: FrameSource) -> None:
        self._frames = frames(source)
        self._latest: tuple[float, Frame] | None = None
        self._error: BaseException | None = None
        self._ready = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()
        self._closed = False

    def _run(self) -> None:
        try:
            for pair in self._frames:
                with self._ready:
                    self._latest = pair
                    self._ready.notify_all()
                if self._stop.is_set():
                    break
        except BaseException as exc:  # reported to the reader
            with self._ready:
                self._error = exc
        finally:
            with self._ready:
                self._stop.set()
                self._ready.notify_all()

    def latest(self, timeout: float = 2.0) -> tuple[float, Frame]:
        """The newest (timestamp, frame), waiting up to ``timeout`` s for the first one."""
        with self._ready:
            if self._latest is None and not self._stop.is_set():
                self._ready.wait(timeout)
            if self._error is not None:
                raise CameraError(f"the camera failed: {self._error}") from self._error
            if self._latest is None:
                raise CameraError("the camera gave no frame")
            return self._latest

    def close(self) -> None:
        """Stop reading and drop the last frame; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join(timeout=5.0)
        with self._ready:
            self._latest = None
        close = getattr(self._frames, "close", None)
        if callable(close) and not self._thread.is_alive():
            close()


class CameraContext:
    """A :class:`~speechbandit.context.ContextSource` that looks at the camera when asked.

    Asked as a visitor approaches and again at their first words, it looks
    at the newest frame and answers ``group`` and ``crowd``
    (:class:`SceneContext`), or ``{}`` when nobody stands near. Merge it with
    an :class:`~speechbandit.context.AskDirectionDetector` through
    :class:`~speechbandit.robot.config.MergedContext` so the policy also
    hears whether they ask the way.

    Parameters
    ----------
    camera : Camera, CameraListener, or a function returning a frame
        Where the frame comes from. A :class:`CameraListener` is not read
        again: its last frame's context is answered.
    scene : SceneContext, optional
        Default: ``SceneContext()``.

    Examples
    --------
    >>> import numpy as np
    >>> from speechbandit.context import AskDirectionDetector
    >>> from speechbandit.robot.config import MergedContext
    >>> source = CameraContext(lambda: np.zeros((120, 160, 3), np.uint8))
    >>> MergedContext([source, AskDirectionDetector()]).context("Where is the cafe?")
    {'ask_direction': 'yes'}
    """

    def __init__(
        self,
        camera: Camera | CameraListener | Callable[[], Frame],
        *,
        scene: SceneContext | None = None,
    ) -> None:
        if not isinstance(camera, (Camera, CameraListener)) and not callable(camera):
            raise InvalidArgumentError(
                f"'camera' must be a Camera, a CameraListener or a function giving a frame, "
                f"got {camera!r}"
            )
        if scene is not None and not isinstance(scene, SceneContext):
            raise InvalidArgumentError(f"'scene' must be a SceneContext, got {scene!r}")
        self.camera = camera
        self.scene = SceneContext() if scene is None else scene

    def __repr__(self) -> str:
        return f"CameraContext({self.camera!r})"

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """``group`` and ``crowd`` seen now (``{}``: nobody near)."""
        if isinstance(self.camera, CameraListener):
            return dict(self.camera.last_context)
        if isinstance(self.camera, Camera):
            frame = self.camera.latest()[1]
        else:
            frame = self.camera()
        return self.scene.context(np.asarray(frame))
