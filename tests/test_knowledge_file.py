"""The mall's knowledge is a TOML data file read by a small loader, with clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from speechbandit.adapters.gpt import DEMO_MALL, DEMO_MALL_JA
from speechbandit.adapters.gpt.knowledge import FacilityKnowledge, Place, read_knowledge
from speechbandit.errors import InvalidDataError

SMALL = """
name = "Tiny Mall"
robot_location = "the door"
robot_floor = 1

[floors]
"1" = "everything"
"-1" = "the car park"

[[places]]
name = "Cafe"
kind = "restaurant"
floor = 1
directions = "on your left"
keywords = ["Coffee"]
"""


def test_the_shipped_malls_are_read_from_their_files() -> None:
    """DEMO_MALL and DEMO_MALL_JA come from the package's TOML files, in both languages."""
    assert DEMO_MALL.language == "en" and DEMO_MALL_JA.language == "ja"
    assert [p.name for p in DEMO_MALL.places][:2] == ["Information desk", "Toilets"]
    assert len(DEMO_MALL.places) == len(DEMO_MALL_JA.places) == 12
    assert DEMO_MALL.place("Bookshop").floor == 2 and DEMO_MALL_JA.place("本屋").floor == 2


def test_a_file_of_yours_reads_to_the_same_objects(tmp_path: Path) -> None:
    """A TOML file gives the FacilityKnowledge written out in code."""
    path = tmp_path / "tiny.toml"
    path.write_text(SMALL, encoding="utf-8")
    expected = FacilityKnowledge(
        name="Tiny Mall",
        robot_location="the door",
        robot_floor=1,
        floors={1: "everything", -1: "the car park"},
        places=[Place("Cafe", "restaurant", 1, "on your left", keywords=["Coffee"])],
    )
    assert read_knowledge(path) == expected
    assert read_knowledge(str(path)).floors == {-1: "the car park", 1: "everything"}


@pytest.mark.parametrize(
    "change, message",
    [
        (('"-1" = "the car park"', 'basement = "the car park"'), r"\[floors\]: keys are floor"),
        (("floor = 1\ndirections", "floor = 7\ndirections"), "'Cafe' is on floor 7"),
        (('kind = "restaurant"', 'kind = "bar"'), r"places\[0\]: kind must be one of"),
        (('keywords = ["Coffee"]', 'colour = "red"'), r"places\[0\]: a place is a table"),
        (("robot_floor = 1", "robot_floor = 1\nowner = 'me'"), r"unknown keys \['owner'\]"),
        (("[[places]]", "[[places]"), "not TOML"),
    ],
)
def test_a_bad_file_names_the_file_and_key(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    """Every malformed file is an InvalidDataError naming the file and where in it."""
    path = tmp_path / "bad.toml"
    path.write_text(SMALL.replace(*change), encoding="utf-8")
    with pytest.raises(InvalidDataError, match=message) as caught:
        read_knowledge(path)
    assert str(path) in str(caught.value)


def test_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    """No file: an InvalidDataError naming it."""
    with pytest.raises(InvalidDataError, match="cannot read the knowledge base"):
        read_knowledge(tmp_path / "none.toml")
