"""What the guide robot knows: a persona and a facility knowledge base.

Both become the system context of every language-model request; the
:class:`~speechbandit.adapters.gpt.TemplateResponder` answers from the
knowledge base alone. :data:`DEMO_MALL` is a small made-up shopping mall.

Examples
--------
>>> from speechbandit.adapters.gpt import DEMO_MALL, floor_name
>>> DEMO_MALL.place("Bookshop").floor, floor_name(2), floor_name(-1)
(2, '2nd floor', 'basement level 1')
>>> print(DEMO_MALL.as_text().splitlines()[0])
Facility: Sakura Mall. The robot stands at the information point by the main entrance, 1st floor.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Final

import attrs

from ...errors import InvalidArgumentError

__all__ = [
    "DEFAULT_PERSONAS",
    "DEMO_MALL",
    "DEMO_MALL_JA",
    "SOTA_PERSONAS",
    "KINDS",
    "LANGUAGES",
    "FacilityKnowledge",
    "Place",
    "floor_name",
    "system_context",
]

#: The kinds of place a knowledge base holds.
KINDS: Final = ("shop", "restaurant", "toilet", "exit", "service")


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
    if value not in KINDS:
        raise InvalidArgumentError(f"kind must be one of {', '.join(KINDS)}; got {value!r}")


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
        One of :data:`KINDS`: shop, restaurant, toilet, exit, service.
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


#: A small made-up mall for demos and tests.
DEMO_MALL: Final = FacilityKnowledge(
    name="Sakura Mall",
    robot_location="the information point by the main entrance, 1st floor",
    robot_floor=1,
    floors={
        -1: "a food market, the supermarket and the car park entrance",
        1: "fashion, cosmetics, a cafe and the information desk",
        2: "shoes, sports and the bookshop",
        3: "the food court and restaurants",
    },
    places=[
        Place(
            "Information desk",
            "service",
            1,
            "walk straight ahead about twenty metres; it is in the middle of the hall",
            details="the staff there can lend wheelchairs and strollers and call lost children",
            hours="10:00 to 21:00",
            keywords=["information", "help desk", "lost and found", "wheelchair", "stroller"],
        ),
        Place(
            "Toilets",
            "toilet",
            1,
            "go past the cafe on your right; they are at the end of that corridor",
            details="there is also a multipurpose toilet with a baby-changing table there",
            keywords=["toilet", "restroom", "bathroom", "washroom", "lavatory", "wc", "loo"],
        ),
        Place(
            "Toilets on the 2nd floor",
            "toilet",
            2,
            "take the escalator on your left up one floor; they are just behind it",
            keywords=["toilet", "restroom", "bathroom", "washroom", "lavatory", "wc"],
        ),
        Place(
            "Main exit",
            "exit",
            1,
            "it is right behind you, through the glass doors",
            details="the bus stop and the taxi stand are just outside",
            keywords=["exit", "way out", "entrance", "bus", "taxi", "outside"],
        ),
        Place(
            "North exit",
            "exit",
            1,
            "walk straight past the information desk to the far end of the hall",
            details="it leads to the train station, about five minutes on foot",
            keywords=["exit", "station", "train"],
        ),
        Place(
            "Car park",
            "exit",
            -1,
            "take the lift on your right down to basement level 1",
            details="the car park pay machines are next to the lift",
            keywords=["parking", "car park", "car", "garage"],
        ),
        Place(
            "Cafe Hana",
            "restaurant",
            1,
            "it is on your right, about ten metres ahead",
            details="it serves coffee, tea and cakes, and has seats by the window",
            hours="9:00 to 20:00",
            keywords=["cafe", "coffee", "tea", "cake"],
        ),
        Place(
            "Supermarket",
            "shop",
            -1,
            "take the escalator on your left down one floor; the supermarket fills the floor",
            details="the food market with fresh fish and vegetables is at its back",
            hours="9:00 to 22:00",
            keywords=["supermarket", "groceries", "food market", "vegetables", "fish"],
        ),
        Place(
            "Bookshop",
            "shop",
            2,
            "take the escalator on your left up one floor; it is straight ahead at the top",
            details="it sells books, magazines and stationery, and has a children's corner",
            hours="10:00 to 21:00",
            keywords=["books", "book", "magazines", "stationery"],
        ),
        Place(
            "Shoe shop",
            "shop",
            2,
            "take the escalator on your left up one floor and turn right",
            details="it has sneakers, formal shoes and children's shoes",
            hours="10:00 to 21:00",
            keywords=["shoes", "shoe", "sneakers", "boots"],
        ),
        Place(
            "Sports shop",
            "shop",
            2,
            "take the escalator on your left up one floor and turn left",
            details="it sells sportswear, running gear and camping goods",
            hours="10:00 to 21:00",
            keywords=["sports", "sportswear", "running", "camping"],
        ),
        Place(
            "Food court",
            "restaurant",
            3,
            "take the lift on your right up to the 3rd floor; the food court is opposite the lift",
            details="it has ramen, sushi, curry and burgers, with seats for five hundred people",
            hours="11:00 to 21:00",
            keywords=[
                "food court",
                "lunch",
                "dinner",
                "eat",
                "food",
                "ramen",
                "sushi",
                "restaurant",
            ],
        ),
    ],
)


#: :data:`DEMO_MALL` in Japanese: the same floors and places, for Japanese-speaking visitors.
DEMO_MALL_JA: Final = FacilityKnowledge(
    name="さくらモール",
    robot_location="1階正面入口のインフォメーション前",
    robot_floor=1,
    language="ja",
    floors={
        -1: "食品売り場、スーパーと駐車場の入口",
        1: "ファッション、化粧品、カフェと総合案内所",
        2: "靴、スポーツ用品と本屋",
        3: "フードコートとレストラン",
    },
    places=[
        Place(
            "総合案内所",
            "service",
            1,
            "まっすぐ20メートルほど進んでください。ホールの中央にあります",
            details="車いすやベビーカーの貸し出しと迷子のお呼び出しができます",
            hours="10時から21時まで",
            keywords=["案内所", "インフォメーション", "落とし物", "車いす", "ベビーカー", "迷子"],
        ),
        Place(
            "トイレ",
            "toilet",
            1,
            "右手のカフェを通り過ぎて、その通路の突き当たりです",
            details="おむつ交換台のある多目的トイレもあります",
            keywords=["トイレ", "お手洗い", "化粧室", "手洗い", "といれ"],
        ),
        Place(
            "2階のトイレ",
            "toilet",
            2,
            "左手のエスカレーターで1つ上の階へ上がると、すぐ後ろにあります",
            keywords=["トイレ", "お手洗い", "化粧室"],
        ),
        Place(
            "正面出口",
            "exit",
            1,
            "すぐ後ろのガラスのドアから出られます",
            details="外にバス停とタクシー乗り場があります",
            keywords=["出口", "入口", "バス", "タクシー", "外"],
        ),
        Place(
            "北出口",
            "exit",
            1,
            "総合案内所の横をまっすぐ通って、ホールの奥まで進んでください",
            details="駅まで歩いて5分ほどです",
            keywords=["出口", "駅", "電車"],
        ),
        Place(
            "駐車場",
            "exit",
            -1,
            "右手のエレベーターで地下1階へ下りてください",
            details="精算機はエレベーターの横にあります",
            keywords=["駐車場", "パーキング", "車"],
        ),
        Place(
            "カフェ・ハナ",
            "restaurant",
            1,
            "右手に10メートルほど進んだところです",
            details="コーヒー、紅茶とケーキがあり、窓際の席もあります",
            hours="9時から20時まで",
            keywords=["カフェ", "喫茶", "コーヒー", "紅茶", "ケーキ"],
        ),
        Place(
            "スーパー",
            "shop",
            -1,
            "左手のエスカレーターで1つ下の階へ下りると、フロア全体がスーパーです",
            details="奥に鮮魚や野菜の食品売り場があります",
            hours="9時から22時まで",
            keywords=["スーパー", "食品", "野菜", "魚", "食料品"],
        ),
        Place(
            "本屋",
            "shop",
            2,
            "左手のエスカレーターで1つ上の階へ上がると、正面にあります",
            details="本、雑誌と文房具があり、子ども向けのコーナーもあります",
            hours="10時から21時まで",
            keywords=["本屋", "書店", "本", "雑誌", "文房具"],
        ),
        Place(
            "靴屋",
            "shop",
            2,
            "左手のエスカレーターで1つ上の階へ上がって、右に曲がってください",
            details="スニーカー、革靴と子ども靴があります",
            hours="10時から21時まで",
            keywords=["靴屋", "靴", "くつ", "スニーカー", "ブーツ"],
        ),
        Place(
            "スポーツ用品店",
            "shop",
            2,
            "左手のエスカレーターで1つ上の階へ上がって、左に曲がってください",
            details="スポーツウェア、ランニング用品とキャンプ用品があります",
            hours="10時から21時まで",
            keywords=["スポーツ", "ランニング", "キャンプ"],
        ),
        Place(
            "フードコート",
            "restaurant",
            3,
            "右手のエレベーターで3階へ上がると、エレベーターの向かいにあります",
            details="ラーメン、寿司、カレーとハンバーガーがあり、500席あります",
            hours="11時から21時まで",
            keywords=[
                "フードコート",
                "レストラン",
                "食事",
                "ランチ",
                "ご飯",
                "ごはん",
                "ラーメン",
                "寿司",
                "食べ",
            ],
        ),
    ],
)
