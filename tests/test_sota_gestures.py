"""Sota axes, gestures and the word-to-gesture table."""

from __future__ import annotations

import math

import pytest
from hypothesis import given

from speechbandit import InvalidArgumentError
from speechbandit.adapters.sota import (
    AXES,
    AXIS_RANGES,
    GESTURES,
    WORD_GESTURES,
    Gesture,
    Keyframe,
    gestures_for,
    mirror,
)
from speechbandit.adapters.sota.axes import check_angles, check_color, check_duration, check_level

from .strategies import sota_bad_angles, sota_poses


def test_axis_ranges_are_the_issues() -> None:
    """The eight axes and their ranges are Sota's, in servo order."""
    assert AXES == (
        "BODY_Y",
        "L_SHOULDER",
        "L_ELBOW",
        "R_SHOULDER",
        "R_ELBOW",
        "HEAD_Y",
        "HEAD_P",
        "HEAD_R",
    )
    assert AXIS_RANGES == {
        "BODY_Y": (-61, 61), "L_SHOULDER": (-180, 60), "L_ELBOW": (-90, 65),
        "R_SHOULDER": (-60, 180), "R_ELBOW": (-65, 90), "HEAD_Y": (-85, 85),
        "HEAD_P": (-27, 5), "HEAD_R": (-30, 30),
    }  # fmt: skip


@given(sota_poses())
def test_valid_poses_become_tenths(pose: dict[str, float]) -> None:
    """A valid pose in degrees becomes tenths of a degree within the range, in servo order."""
    tenths = check_angles(pose)
    assert list(tenths) == [a for a in AXES if a in pose]
    for axis, value in tenths.items():
        low, high = AXIS_RANGES[axis]
        assert low * 10 <= value <= high * 10
        assert math.isclose(value, pose[axis] * 10, abs_tol=0.5)


@given(sota_bad_angles())
def test_bad_angles_raise_value_errors(bad: tuple[str, object]) -> None:
    """Out of range, NaN, infinite or non-numeric angles raise a ValueError naming the axis."""
    axis, value = bad
    with pytest.raises(InvalidArgumentError, match=axis):
        check_angles({axis: value})
    assert issubclass(InvalidArgumentError, InvalidArgumentError)
    assert issubclass(InvalidArgumentError, ValueError)


def test_unknown_and_missing_axes_raise() -> None:
    """An unknown axis, or no axis at all, is an error naming the axes."""
    with pytest.raises(InvalidArgumentError, match="unknown axis 'NECK'"):
        check_angles({"NECK": 0})
    with pytest.raises(InvalidArgumentError, match="at least one axis"):
        check_angles({})


@pytest.mark.parametrize("duration", [-1, 10_001, 0.5, "100", None, True, math.nan])
def test_bad_durations_raise(duration: object) -> None:
    """Durations must be integers in 0..10000 ms."""
    with pytest.raises(InvalidArgumentError, match="duration_ms"):
        check_duration(duration)


@pytest.mark.parametrize("level", [-1, 256, 1.0, "1", None, False])
def test_bad_levels_and_colors_raise(level: object) -> None:
    """Brightness and colour channels must be integers in 0..255."""
    with pytest.raises(InvalidArgumentError):
        check_level("mouth", level)
    with pytest.raises(InvalidArgumentError):
        check_color("left", (0, level, 0))
    with pytest.raises(InvalidArgumentError):
        check_color("left", (0, 0))


def test_library_gestures_are_valid_and_mirrored() -> None:
    """Every built-in gesture stays in range, fits a frame, and left/right pairs mirror."""
    assert {"point_left", "point_right", "bow", "nod", "wave", "home"} <= set(GESTURES)
    for name, gesture in GESTURES.items():
        assert gesture.name == name
        for keyframe in gesture.keyframes:
            check_angles(keyframe.pose())
        assert gesture.duration_s > 0
    assert mirror(GESTURES["point_left"]) == GESTURES["point_right"]
    assert mirror(GESTURES["look_right"]) == GESTURES["look_left"]
    assert mirror(mirror(GESTURES["wave"]), "wave") == GESTURES["wave"]


def test_gesture_validation() -> None:
    """Gestures need a lowercase name and 1-16 keyframes; keyframes need valid angles."""
    frame = Keyframe(100, {"HEAD_Y": 10})
    with pytest.raises(InvalidArgumentError):
        Gesture("Bad Name", [frame])
    with pytest.raises(InvalidArgumentError):
        Gesture("empty", [])
    with pytest.raises(InvalidArgumentError):
        Gesture("long", [frame] * 17)
    with pytest.raises(InvalidArgumentError):
        Keyframe(100, {"HEAD_Y": 90})
    with pytest.raises(InvalidArgumentError):
        Keyframe(-5, {"HEAD_Y": 0})


def test_word_table_is_about_forty_entries_in_both_languages() -> None:
    """The table has about forty entries, English and Japanese, all naming known gestures."""
    assert 38 <= len(WORD_GESTURES) <= 50
    assert len({phrase for phrase, _ in WORD_GESTURES}) == len(WORD_GESTURES)
    assert any(not phrase.isascii() for phrase, _ in WORD_GESTURES)
    assert sum(phrase.isascii() for phrase, _ in WORD_GESTURES) >= 15
    assert {gesture for _, gesture in WORD_GESTURES} <= set(GESTURES)
    for phrase in ("that way", "on your left", "右", "左", "こちら"):
        assert phrase in dict(WORD_GESTURES)


@pytest.mark.parametrize(
    ("text", "facing", "expected"),
    [
        ("The shop is on your left.", True, ["point_right"]),
        ("The shop is on your left.", False, ["point_left"]),
        ("Turn RIGHT at the corner, then go that way.", False, ["point_right", "point_forward"]),
        ("All right, thank you!", True, ["nod", "bow"]),
        ("It is leftover cake.", True, []),
        ("エレベーターは右です。こちらへどうぞ。", False, ["point_right", "beckon"]),
        ("左側の左", False, ["point_left"]),
        ("Hello hello hello, welcome! Upstairs, yes.", True, ["wave", "arms_open", "point_up"]),
        ("", True, []),
    ],
)
def test_gestures_for_utterances(text: str, facing: bool, expected: list[str]) -> None:
    """Phrases match whole words in order, longest first, mirrored when facing, at most three."""
    assert gestures_for(text, facing_listener=facing) == expected


def test_gestures_for_validates() -> None:
    """gestures_for rejects non-text, a bad limit and a malformed table."""
    with pytest.raises(InvalidArgumentError):
        gestures_for(None)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        gestures_for("left", limit=0)
    with pytest.raises(InvalidArgumentError):
        gestures_for("left", [("left",)])  # type: ignore[list-item]
    assert gestures_for("left right left", limit=5, facing_listener=False) == [
        "point_left", "point_right", "point_left"
    ]  # fmt: skip
