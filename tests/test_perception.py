"""speechbandit.perception with real OpenCV on scenes composed from a public-domain photograph."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
pytest.importorskip("skimage")

from speechbandit import InvalidArgumentError  # noqa: E402
from speechbandit.context import PAPER_CONTEXT, AskDirectionDetector  # noqa: E402
from speechbandit.perception import (  # noqa: E402
    Camera,
    CameraContext,
    CameraError,
    CameraListener,
    PeopleDetector,
    SceneContext,
    frames,
)
from speechbandit.robot.config import MergedContext  # noqa: E402
from speechbandit.robot.listener import (  # noqa: E402
    Arrival,
    Departure,
    EndOfInput,
    Utterance,
)

from .kit_laws import check_context_source, check_listener  # noqa: E402
from .scenes import SCENES, background, place, scene  # noqa: E402

SMALL = (320, 240)


@pytest.fixture(scope="module")
def detector() -> PeopleDetector:
    return PeopleDetector()


@pytest.fixture(scope="module")
def small_frames() -> dict[str, Any]:
    width, height = SMALL
    return {
        "empty": scene(width=width, height=height),
        "visitor": scene([(1.0, 0.0)], width=width, height=height),
        "group": scene([(1.0, -0.3), (1.2, 0.35)], width=width, height=height),
    }


@pytest.mark.parametrize("name", list(SCENES))
def test_composed_scenes_count_people_and_give_the_paper_context(
    name: str, detector: PeopleDetector
) -> None:
    """Each composed scene: every person found, and SceneContext's group and crowd right."""
    people, expected = SCENES[name]
    frame = scene(people)
    found = detector.detect(frame)
    assert len(found) == len(people)
    assert [p.kind for p in found] == ["face"] * len(people)
    context = SceneContext(detector).context(frame)
    assert context == expected
    PAPER_CONTEXT.check(context)  # in the paper's levels


def test_distance_follows_the_face_width(detector: PeopleDetector) -> None:
    """A face placed at d metres reads about d metres away, nearest first, left negative."""
    for distance in (0.8, 1.2, 2.0):
        (person,) = detector.detect(scene([(distance, -0.2)]))
        assert person.distance == pytest.approx(distance, rel=0.2)
        assert person.lateral < 0
    two = detector.detect(scene([(2.0, 0.5), (1.0, -0.3)]))
    assert [round(p.distance) for p in two] == [1, 2]


def test_calibration_measures_the_focal_length(detector: PeopleDetector) -> None:
    """A camera with a longer lens: calibrating on one frame at 2 m fixes later distances."""
    long_lens = 900.0
    frame = place(background(), 2.0, focal=long_lens)
    naive = detector.detect(frame)[0].distance
    assert naive < 1.7  # the frame's width as focal length puts them too near
    calibrated = detector.calibrated(frame, 2.0)
    assert calibrated.focal_length == pytest.approx(long_lens, rel=0.15)
    later = calibrated.detect(place(background(), 3.0, focal=long_lens))[0]
    assert later.distance == pytest.approx(3.0, rel=0.2)
    with pytest.raises(InvalidArgumentError, match="exactly one face"):
        detector.calibrated(background(), 2.0)


def test_profiles_and_bodies_add_no_false_or_double_people(
    small_frames: dict[str, Any],
) -> None:
    """The slower detectors find the same people on the composed scenes, none twice."""
    thorough = PeopleDetector(profiles=True, bodies=True)
    assert thorough.detect(small_frames["empty"]) == []
    found = thorough.detect(small_frames["group"])
    assert [p.kind for p in found] == ["face", "face"]
    assert SceneContext(thorough).context(small_frames["group"]) == {
        "group": "group",
        "crowd": "no",
    }


def test_near_and_far_decide_group_and_crowd(detector: PeopleDetector) -> None:
    """A visitor farther than near is no visitor; bystanders farther than far are no crowd."""
    frame = scene(SCENES["visitor with bystanders"][0])
    assert SceneContext(detector, near=0.5, far=5.0).context(frame) == {}
    assert SceneContext(detector, near=1.5, far=2.0).context(frame) == {
        "group": "single",
        "crowd": "no",
    }
    # A bystander beside the visitor, within near of them, is their group.
    assert SceneContext(detector, near=3.0, far=5.0).context(frame)["group"] == "group"


def test_bad_frames_and_settings_are_refused(detector: PeopleDetector) -> None:
    """Frames that are not RGB uint8 and impossible settings raise, naming the problem."""
    for bad in (np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3)), [[0]], None):
        with pytest.raises(InvalidArgumentError, match="RGB uint8"):
            detector.detect(bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="greater than 'near'"):
        SceneContext(detector, near=3.0, far=2.0)
    with pytest.raises(InvalidArgumentError, match="focal_length"):
        PeopleDetector(focal_length=-1)
    with pytest.raises(InvalidArgumentError, match="scale_factor"):
        PeopleDetector(scale_factor=1.0)


# -- the listener ---------------------------------------------------------------------


def _timeline(small_frames: dict[str, Any], script: str, fps: float = 10.0) -> list[Any]:
    """One frame per letter: e empty, v visitor, g group."""
    names = {"e": "empty", "v": "visitor", "g": "group"}
    return [(i / fps, small_frames[names[c]]) for i, c in enumerate(script)]


def _events(listener: CameraListener) -> list[tuple[float, Any]]:
    out = []
    while True:
        event = listener.listen(5.0)
        if event is None:
            continue
        out.append((round(listener.clock, 2), event))
        if isinstance(event, EndOfInput):
            return out


def test_one_visit_with_missed_frames_is_one_arrival_and_one_departure(
    small_frames: dict[str, Any],
) -> None:
    """Hysteresis: faces missed for a few frames and a one-frame ghost cause no flapping."""
    script = "eveeeeee" + "vvvvvvvvvv" + "eee" + "vvvvvvvvvv" + "e" * 25
    events = _events(CameraListener(_timeline(small_frames, script)))
    assert [type(e).__name__ for _, e in events] == ["Arrival", "Departure", "EndOfInput"]
    (t_arrive, arrival), (t_leave, _), _ = events
    assert arrival == Arrival({"group": "single", "crowd": "no"})
    assert t_arrive == pytest.approx(0.8 + 0.5)  # near from 0.8 s, for arrive_after
    assert t_leave == pytest.approx(3.0 + 2.0)  # last near at 3.0 s, for leave_after


def test_two_visits_and_the_groups_context(small_frames: dict[str, Any]) -> None:
    """Two visits give two arrivals, each with the context most of its frames showed."""
    script = "gggggggvgg" + "e" * 22 + "vvvvvvv" + "e" * 21
    listener = CameraListener(_timeline(small_frames, script))
    events = [e for _, e in _events(listener)]
    assert events == [
        Arrival({"group": "group", "crowd": "no"}),
        Departure(),
        Arrival({"group": "single", "crowd": "no"}),
        Departure(),
        EndOfInput(),
    ]
    assert listener.frames_seen == len(script)


def test_a_visitor_still_there_at_the_end_departs_before_the_end(
    small_frames: dict[str, Any],
) -> None:
    """The end of the video closes the visit: Departure, then EndOfInput."""
    events = [e for _, e in _events(CameraListener(_timeline(small_frames, "eevvvvvvvv")))]
    assert events == [Arrival({"group": "single", "crowd": "no"}), Departure(), EndOfInput()]


class _Script:
    """A speech listener that says its lines, one per listen, then ends."""

    def __init__(self, lines: list[str | None], *, live: bool = False) -> None:
        self.lines = list(lines)
        self.live = live
        self.closed = False

    def listen(self, timeout: float | None) -> Any:
        if not self.lines:
            return EndOfInput()
        line = self.lines.pop(0)
        return None if line is None else Utterance(line)

    def close(self) -> None:
        self.closed = True


def test_speech_is_merged_and_its_end_ends_nothing(small_frames: dict[str, Any]) -> None:
    """A recording's utterances come once a visitor is there; the camera's end ends the input."""
    speech = _Script(["Where is the cafe?", "Thanks!"])
    listener = CameraListener(_timeline(small_frames, "eevvvvvvv" + "e" * 21), speech=speech)
    events = [e for _, e in _events(listener)]
    assert events == [
        Arrival({"group": "single", "crowd": "no"}),
        Utterance("Where is the cafe?"),
        Utterance("Thanks!"),
        Departure(),
        EndOfInput(),
    ]
    listener.close()
    assert speech.closed


def test_a_live_microphone_heard_with_nobody_near_is_dropped(
    small_frames: dict[str, Any],
) -> None:
    """Words said before anyone comes near are not a visitor's: dropped and counted."""
    # Heard at the first look, then nothing while the visitor comes near (0.1 s to 0.6 s).
    speech = _Script(["Hey, look at the robot!", *[None] * 6, "Where is the cafe?"], live=True)
    listener = CameraListener(_timeline(small_frames, "evvvvvvv" + "e" * 21), speech=speech)
    events = [e for _, e in _events(listener)]
    assert events == [
        Arrival({"group": "single", "crowd": "no"}),
        Utterance("Where is the cafe?"),
        Departure(),
        EndOfInput(),
    ]
    assert listener.unheard == 1


def _write_video(path: Path, small_frames: dict[str, Any], script: str, fps: float = 10.0) -> Path:
    names = {"e": "empty", "v": "visitor", "g": "group"}
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, SMALL)
    assert writer.isOpened()
    for letter in script:
        writer.write(cv2.cvtColor(small_frames[names[letter]], cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_a_video_of_one_visit_gives_one_arrival_and_one_departure(
    tmp_path: Path, small_frames: dict[str, Any]
) -> None:
    """A video file written with OpenCV plays on its own clock, faster than real time."""
    script = "e" * 5 + "v" * 6 + "e" + "v" * 8 + "e" * 14
    video = _write_video(tmp_path / "visit.avi", small_frames, script, fps=5.0)
    events = _events(CameraListener(video))
    assert [e for _, e in events] == [
        Arrival({"group": "single", "crowd": "no"}),
        Departure(),
        EndOfInput(),
    ]
    assert events[0][0] == pytest.approx(1.0 + 0.5, abs=0.21)  # near from 1.0 s
    assert events[1][0] == pytest.approx(3.8 + 2.0, abs=0.21)  # last near at 3.8 s


def test_the_listener_and_the_context_source_keep_the_kits_laws(
    tmp_path: Path, small_frames: dict[str, Any]
) -> None:
    """The listener laws (events, a lasting end, idempotent close); CameraContext's too."""
    video = _write_video(tmp_path / "laws.avi", small_frames, "e" * 3 + "v" * 8 + "e" * 22)
    events = check_listener(lambda: CameraListener(video))
    assert [type(e) for e in events] == [Arrival, Departure]
    frame = small_frames["visitor"]
    check_context_source(CameraContext(lambda: frame))


def test_the_camera_context_merges_with_the_ask_direction_detector(
    small_frames: dict[str, Any],
) -> None:
    """MergedContext: the camera's group and crowd, then whether the first words ask the way."""
    frame = {"now": small_frames["group"]}
    merged = MergedContext([CameraContext(lambda: frame["now"]), AskDirectionDetector()])
    assert merged.context(None) == {"group": "group", "crowd": "no"}
    assert merged.context("How do I get to the station?") == {
        "group": "group",
        "crowd": "no",
        "ask_direction": "yes",
    }
    frame["now"] = small_frames["empty"]
    assert merged.context("Hello") == {"ask_direction": "no"}


def test_a_camera_reads_the_newest_frame_and_a_listener_answers_its_last(
    small_frames: dict[str, Any],
) -> None:
    """Camera keeps only the newest frame; CameraContext on a listener reads no frame again."""
    pairs = _timeline(small_frames, "e" * 5 + "v")
    with Camera(pairs) as camera:
        stamp, frame = camera.latest()
        assert CameraContext(camera).context() in ({}, {"group": "single", "crowd": "no"})
    listener = CameraListener(_timeline(small_frames, "vvvvvv"))
    assert listener.listen(5.0) == Arrival({"group": "single", "crowd": "no"})
    assert CameraContext(listener).context() == {"group": "single", "crowd": "no"}


def test_no_frame_is_kept(small_frames: dict[str, Any]) -> None:
    """Privacy: after listening, the listener holds no image, only counts and the context."""
    listener = CameraListener(_timeline(small_frames, "vvvvvvv"))
    listener.listen(5.0)
    held = [
        name
        for name, value in vars(listener).items()
        if isinstance(value, np.ndarray)
        or (isinstance(value, tuple) and any(isinstance(v, np.ndarray) for v in value))
    ]
    assert held == []


def test_bad_sources_are_refused(tmp_path: Path) -> None:
    """A missing file, a file that is no video, a negative index, bad pairs: clear errors."""
    with pytest.raises(CameraError, match="no video file"):
        CameraListener(tmp_path / "missing.avi")
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video")
    with pytest.raises(CameraError, match="cannot open"):
        CameraListener(junk)
    with pytest.raises(InvalidArgumentError, match=">= 0"):
        frames(-1)
    with pytest.raises(InvalidArgumentError, match="camera index"):
        frames(3.5)  # type: ignore[arg-type]
    listener = CameraListener([(1.0, np.zeros((4, 4, 3), np.uint8)), (0.5, None)])  # type: ignore[list-item]
    with pytest.raises(InvalidArgumentError, match="go back|RGB"):
        while not isinstance(listener.listen(1.0), EndOfInput):
            pass
    with pytest.raises(InvalidArgumentError, match="leave_after"):
        CameraListener([], leave_after=0)
