"""Arms: the paper's six, grids, look-up and stored form."""

from __future__ import annotations

import json

import pytest

from speechbandit import (
    SPEECH_ARMS,
    Arm,
    InvalidArgumentError,
    NamedArm,
    SpeechArm,
    StateFormatError,
    UnknownArmError,
    arm_from_dict,
    arm_grid,
    arm_to_dict,
    find_arm,
)


def test_paper_arms_in_paper_order() -> None:
    """SPEECH_ARMS are the paper's six arms in the order SC, SD, NC, ND, FC, FD."""
    assert [a.name for a in SPEECH_ARMS] == ["SC", "SD", "NC", "ND", "FC", "FD"]
    assert [(a.rate, a.verbosity) for a in SPEECH_ARMS[:2]] == [
        ("slow", "concise"),
        ("slow", "detailed"),
    ]
    assert SPEECH_ARMS[5] == SpeechArm("fast", "detailed")


def test_arms_are_hashable_frozen_and_satisfy_the_protocol() -> None:
    """Arms hash by value, cannot be changed and are Arm instances."""
    arm = SpeechArm("slow", "concise")
    assert {arm: 1}[SpeechArm("slow", "concise")] == 1
    assert isinstance(arm, Arm) and isinstance(NamedArm("x"), Arm)
    with pytest.raises(AttributeError):
        arm.rate = "fast"  # type: ignore[misc]


def test_grid_generates_names_and_falls_back_when_initials_clash() -> None:
    """arm_grid makes every combination, with initials or full names when initials clash."""
    grid = arm_grid(["slowest", "slow", "normal", "fast"], ["concise", "medium", "detailed"])
    assert len(grid) == 12
    assert len({a.name for a in grid}) == 12
    assert grid[0].name == "slowest-concise"
    assert [a.name for a in arm_grid(["slow", "fast"], ["concise"])] == ["SC", "FC"]


@pytest.mark.parametrize(
    ("rates", "verbosities"),
    [([], ["concise"]), (["slow"], []), (["slow", "slow"], ["concise"]), ([""], ["concise"])],
)
def test_grid_rejects_bad_levels(rates: list[str], verbosities: list[str]) -> None:
    """Empty, repeated or blank levels are errors."""
    with pytest.raises(InvalidArgumentError):
        arm_grid(rates, verbosities)


def test_find_arm_by_name_and_unknown_name_error() -> None:
    """Arms are found by name; an unknown name names the known ones."""
    assert find_arm(SPEECH_ARMS, "FC") == SpeechArm("fast", "concise")
    with pytest.raises(UnknownArmError, match="no arm is named 'XX'.*SC, SD"):
        find_arm(SPEECH_ARMS, "XX")


def test_arm_validation() -> None:
    """A speech arm needs non-empty string levels."""
    with pytest.raises(InvalidArgumentError):
        SpeechArm("", "concise")
    with pytest.raises(InvalidArgumentError):
        SpeechArm("slow", 3)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        NamedArm("")


def test_arm_dict_round_trip() -> None:
    """Arms survive a JSON round trip; malformed stored arms are clear errors."""
    for arm in (*SPEECH_ARMS, NamedArm("greet"), SpeechArm("slow", "concise", name="custom")):
        assert arm_from_dict(json.loads(json.dumps(arm_to_dict(arm)))) == arm
    with pytest.raises(StateFormatError):
        arm_from_dict({"type": "speech", "name": "SC"})
    with pytest.raises(StateFormatError):
        arm_from_dict({"type": "robot"})
    with pytest.raises(InvalidArgumentError):
        arm_to_dict(object())  # type: ignore[arg-type]
