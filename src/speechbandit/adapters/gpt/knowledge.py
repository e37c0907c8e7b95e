"""What the guide robot knows: a persona and a facility knowledge base.

Both become the system context of every language-model request; the
:class:`~speechbandit.adapters.gpt.TemplateResponder` answers from the
knowledge base alone. :data:`DEMO_MALL` is a small made-up shopping mall, read
from a TOML file shipped in the package (:func:`read_knowledge` reads yours).

Examples
--------
>>> from speechbandit.adapters.gpt import DEMO_MALL, floor_name
>>> DEMO_MALL.place("Bookshop").floor, floor_name(2), floor_name(-1)
(2, '2nd floor', 'basement level 1')
>>> print(DEMO_MALL.as_text().splitlines()[0])
Facility: Sakura Mall. The robot stands at the information point by the main entrance, 1st floor.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable, Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Final

import attrs

from ..._deprecated import renamed_names
from ...errors import InvalidArgumentError, InvalidDataError

__all__ = [
    "DEFAULT_PERSONAS",
    "DEMO_MALL",
    "DEMO_MALL_JA",
    "SOTA_PERSONAS",
    "PLACE_KINDS",
    "LANGUAGES",
    "FacilityKnowledge",
    "Place",
    "floor_name",
    "knowledge_from_dict",
    "read_knowledge",
    "system_context",
]

#: The kinds of place a knowledge base holds.
PLACE_KINDS: Final = ("shop", "restaurant", "toilet", "exit", "service")


def floor_name(floor: int, language: str = "en") -> str:
    """A floor number in words: 1 is the ``"1st floor"``, -1 ``"basement level 1"``.

    In Japanese (``language="ja"``) 1 is ``"1階"`` and -1 ``"地下1階"``.
    """
    if isinstance(floor, bool) or not isinstance(floor, int) or floor == 0:
        raise InvalidArgumentError(f"a floor is a non-zero int (-1 is the basement), got {floor!r}")
    if language == "ja":
        return f"地下{-floor}階" if floor < 0 else f"{floor}階"
    if floor < 0:
        return f"basement level {-floor}"
    suffix = "th" if 10 <= floor % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(floor % 10, "th")
    return f"{floor}{suffix} floor"


def _text(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if not isinstance(value, str) or not value.strip():
        raise InvalidArgumentError(f"{attribute.name} must be a non-empty string, got {value!r}")


def _optional_text(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if not isinstance(value, str):
        raise InvalidArgumentError(f"{attribute.name} must be a string, got {value!r}")


def _kind(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if value not in PLACE_KINDS:
        raise InvalidArgumentError(f"kind must be one of {', '.join(PLACE_KINDS)}; got {value!r}")


def _floor(instance: object, attribute: attrs.Attribute[int], value: object) -> None:
    floor_name(value)  # type: ignore[arg-type]


def _keywords(value: Iterable[str]) -> tuple[str, ...]:
    if isinstance(value, str):
        raise InvalidArgumentError(f"keywords must be a list of phrases, not one string: {value!r}")
    words = tuple(value)
    for word in words:
        if not isinstance(word, str) or not word.strip():
            raise InvalidArgumentError(f"a keyword must be a non-empty string, got {word!r}")
    return tuple(word.strip().lower() for word in words)


@attrs.frozen
class Place:
    """One place a visitor may ask for.

    Parameters
    ----------
    name : str
        As the robot says it (``"Bookshop"``).
    kind : str
        One of :data:`PLACE_KINDS`: shop, restaurant, toilet, exit, service.
    floor : int
        1 is the ground floor, -1 the first basement level.
    directions : str
        The route from the robot, as a clause (``"take the escalator up one floor ..."``).
    details : str, optional
        More to say in a detailed answer (what is sold, landmarks, ...).
    hours : str, optional
        Opening hours, as said (``"10:00 to 21:00"``).
    keywords : list of str, optional
        Words a visitor may use for it besides its name (``"books"``, ``"restroom"``).
    """

    name: str = attrs.field(validator=_text)
    kind: str = attrs.field(validator=_kind)
    floor: int = attrs.field(validator=_floor)
    directions: str = attrs.field(validator=_text)
    details: str = attrs.field(default="", validator=_optional_text)
    hours: str = attrs.field(default="", validator=_optional_text)
    keywords: tuple[str, ...] = attrs.field(default=(), converter=_keywords)


#: The languages a knowledge base (and the template responder) can be written in.
LANGUAGES: Final = ("en", "ja")


def _language(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if value not in LANGUAGES:
        raise InvalidArgumentError(f"language must be one of {', '.join(LANGUAGES)}; got {value!r}")


def _floors(value: Mapping[int, str]) -> dict[int, str]:
    if not isinstance(value, Mapping):
        raise InvalidArgumentError(f"floors must be a mapping of floor to summary, got {value!r}")
    for floor in value:
        floor_name(floor)
    return dict(sorted(value.items()))


def _places(value: Iterable[Place]) -> tuple[Place, ...]:
    if isinstance(value, (str, bytes)):
        raise InvalidArgumentError("places must be a list of Place values")
    return tuple(value)


@attrs.frozen
class FacilityKnowledge:
    """A facility's floors and places, and where the robot stands.

    Parameters
    ----------
    name : str
        The facility (``"Sakura Mall"``).
    robot_location : str
        Where the robot stands, for the routes' starting point.
    robot_floor : int
        The robot's floor; ties between places go to the nearest one.
    floors : mapping of int to str
        A summary of each floor (``{2: "shoes, sports and books"}``).
    places : list of Place
        Every place; names must be unique and on a listed floor.
    language : {"en", "ja"}
        The language its texts are written in (:data:`LANGUAGES`).
    """

    name: str = attrs.field(validator=_text)
    robot_location: str = attrs.field(validator=_text)
    robot_floor: int = attrs.field(validator=_floor)
    floors: Mapping[int, str] = attrs.field(converter=_floors, hash=False)
    places: tuple[Place, ...] = attrs.field(converter=_places)
    language: str = attrs.field(default="en", validator=_language)

    def __attrs_post_init__(self) -> None:
        if not self.floors:
            raise InvalidArgumentError("a facility needs at least one floor")
        for floor, summary in self.floors.items():
            floor_name(floor)
            if not isinstance(summary, str) or not summary.strip():
                raise InvalidArgumentError(
                    f"the summary of floor {floor} must be a non-empty string"
                )
        if self.robot_floor not in self.floors:
            raise InvalidArgumentError(f"robot_floor {self.robot_floor} is not one of the floors")
        seen: set[str] = set()
        for place in self.places:
            if not isinstance(place, Place):
                raise InvalidArgumentError(f"places must be Place values, got {place!r}")
            if place.name.lower() in seen:
                raise InvalidArgumentError(f"two places are named {place.name!r}")
            seen.add(place.name.lower())
            if place.floor not in self.floors:
                raise InvalidArgumentError(
                    f"{place.name!r} is on floor {place.floor}, which is not one of the floors"
                )

    def place(self, name: str) -> Place:
        """The place called ``name`` (case-insensitive)."""
        for place in self.places:
            if place.name.lower() == str(name).lower():
                return place
        raise InvalidArgumentError(
            f"no place is named {name!r}; the places are {', '.join(p.name for p in self.places)}"
        )

    def on_floor(self, floor: int) -> tuple[Place, ...]:
        """The places on ``floor``, in listed order."""
        return tuple(place for place in self.places if place.floor == floor)

    def as_text(self) -> str:
        """The knowledge base as prompt text, one line per floor and per place."""
        ja = self.language == "ja"
        if ja:
            lines = [f"施設: {self.name}。ロボットの位置: {self.robot_location}。", "フロア:"]
        else:
            lines = [
                f"Facility: {self.name}. The robot stands at {self.robot_location}.",
                "Floors:",
            ]
        lines += [
            f"- {floor_name(floor, self.language)}: {summary}"
            for floor, summary in self.floors.items()
        ]
        lines.append(
            "場所（名前、種類、フロア: ロボットからの道順; 詳細; 営業時間）:"
            if ja
            else "Places (name, kind, floor: route from the robot; details; hours):"
        )
        for place in self.places:
            where = floor_name(place.floor, self.language)
            line = f"- {place.name} ({place.kind}), {where}: {place.directions}"
            if place.details:
                line += f"; {place.details}"
            if place.hours:
                line += f"; {'営業時間 ' if ja else 'open '}{place.hours}"
            lines.append(line)
        return "\n".join(lines)


#: A neutral robot persona, by language; ``{facility}`` is replaced by the facility's name.
DEFAULT_PERSONAS: Final[Mapping[str, str]] = {
    "en": (
        "You are a small, friendly guide robot at {facility}. You talk with visitors who "
        "stop by: greet them, help them find shops, floors, toilets and exits, and say goodbye "
        "warmly. Your words are spoken aloud, so use plain sentences without lists, markdown or "
        "emoji. Use only the facility information below; if it does not say, tell the visitor so "
        "and suggest the information desk."
    ),
    "ja": (
        "あなたは{facility}の案内ロボットです。立ち寄ったお客様にあいさつし、お店・フロア・"
        "トイレ・出口の場所を案内し、最後は気持ちよくお見送りします。あなたの言葉は音声で読み上げ"
        "られるので、箇条書きやマークダウン、絵文字を使わず、自然な日本語の文で話してください。"
        "以下の施設情報だけを使い、わからないことは正直に伝えて総合案内所を勧めてください。"
    ),
}

#: The field study's fixed "Sota" persona, by language.
SOTA_PERSONAS: Final[Mapping[str, str]] = {
    "en": (
        "You are Sota, a small, friendly guide robot at {facility}. You talk with visitors who "
        "stop by: greet them, help them find shops, floors, toilets and exits, and say goodbye "
        "warmly. Your words are spoken aloud, so use plain sentences without lists, markdown or "
        "emoji. Use only the facility information below; if it does not say, tell the visitor so "
        "and suggest the information desk."
    ),
    "ja": (
        "あなたは{facility}の案内ロボット「Sota」です。立ち寄ったお客様にあいさつし、お店・フロア・"
        "トイレ・出口の場所を案内し、最後は気持ちよくお見送りします。あなたの言葉は音声で読み上げ"
        "られるので、箇条書きやマークダウン、絵文字を使わず、自然な日本語の文で話してください。"
        "以下の施設情報だけを使い、わからないことは正直に伝えて総合案内所を勧めてください。"
    ),
}


def system_context(persona: str, knowledge: FacilityKnowledge, instruction: str) -> str:
    """The system text of one turn: persona, knowledge base, then the verbosity instruction.

    The instruction comes last so the persona and knowledge base form a
    prefix that stays the same from turn to turn (servers cache it).
    """
    return (
        f"{persona.replace('{facility}', knowledge.name)}\n\n{knowledge.as_text()}\n\n{instruction}"
    )


_PLACE_KEYS: Final = ("name", "kind", "floor", "directions", "details", "hours", "keywords")
_FACILITY_KEYS: Final = ("name", "language", "robot_location", "robot_floor", "floors", "places")


def knowledge_from_dict(data: Mapping[str, Any], where: str = "knowledge") -> FacilityKnowledge:
    """A :class:`FacilityKnowledge` from its plain form (a TOML file's tables, say).

    The form has the fields of :class:`FacilityKnowledge`; ``floors`` maps
    floor numbers, as strings, to summaries, and ``places`` is a list of
    tables with the fields of :class:`Place`. A bad value is an
    :class:`~speechbandit.errors.InvalidDataError` naming ``where`` and the key.
    """
    if not isinstance(data, Mapping):
        raise InvalidDataError(f"{where}: a knowledge base is a table, got {data!r}")
    unknown = sorted(set(data) - set(_FACILITY_KEYS))
    if unknown:
        raise InvalidDataError(f"{where}: unknown keys {unknown}; the keys are {_FACILITY_KEYS}")
    floors = data.get("floors", {})
    places = data.get("places", [])
    if not isinstance(floors, Mapping) or not isinstance(places, list):
        raise InvalidDataError(f"{where}: [floors] must be a table and [[places]] a list")
    try:
        numbered = {int(floor): summary for floor, summary in floors.items()}
    except ValueError:
        raise InvalidDataError(
            f'{where}: [floors]: keys are floor numbers ("-1", "1", ...), got {sorted(floors)}'
        ) from None
    built = []
    for index, place in enumerate(places):
        extra = sorted(set(place) - set(_PLACE_KEYS)) if isinstance(place, Mapping) else []
        if not isinstance(place, Mapping) or extra:
            raise InvalidDataError(
                f"{where}: places[{index}]: a place is a table of {_PLACE_KEYS}, got {place!r}"
            )
        try:
            built.append(Place(**place))
        except (InvalidArgumentError, TypeError) as exc:
            raise InvalidDataError(f"{where}: places[{index}]: {exc}") from None
    options = {
        key: data[key]
        for key in ("name", "language", "robot_location", "robot_floor")
        if key in data
    }
    try:
        return FacilityKnowledge(floors=numbered, places=built, **options)
    except (InvalidArgumentError, TypeError) as exc:
        raise InvalidDataError(f"{where}: {exc}") from None


def read_knowledge(source: str | os.PathLike[str] | Traversable) -> FacilityKnowledge:
    """A facility's knowledge base from a TOML file (see ``facilities/sakura-mall.en.toml``).

    Examples
    --------
    >>> from importlib.resources import files
    >>> mall = read_knowledge(files("speechbandit.adapters.gpt") / "facilities/sakura-mall.en.toml")
    >>> mall == DEMO_MALL
    True
    """
    where = str(source)
    readable = Path(source) if isinstance(source, (str, os.PathLike)) else source
    try:
        text = readable.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidDataError(f"{where}: cannot read the knowledge base: {exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidDataError(f"{where}: not TOML: {exc}") from None
    return knowledge_from_dict(data, where)


_FACILITIES: Final = resources.files(__package__) / "facilities"

#: A small made-up mall for demos and tests (``facilities/sakura-mall.en.toml``).
DEMO_MALL: Final = read_knowledge(_FACILITIES / "sakura-mall.en.toml")

#: :data:`DEMO_MALL` in Japanese: the same floors and places, for Japanese-speaking visitors.
DEMO_MALL_JA: Final = read_knowledge(_FACILITIES / "sakura-mall.ja.toml")


__getattr__ = renamed_names(__name__, globals(), {"KINDS": "PLACE_KINDS"})
