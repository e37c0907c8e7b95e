"""TemplateResponder: offline route answers from the knowledge base, concise or detailed.

It answers in English, and in Japanese when the visitor speaks Japanese
(and a Japanese knowledge base is given: :data:`DEMO_MALL_JA` beside
:data:`DEMO_MALL` by default).
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Mapping, Sequence
from typing import Final

from ...closable import Closable
from ...errors import ClosedError, InvalidArgumentError, UnknownNameError
from .knowledge import DEMO_MALL, DEMO_MALL_JA, FacilityKnowledge, Place, floor_name
from .responder import ChatTurn, check_history, check_user_text

__all__ = ["TEMPLATE_VERBOSITIES", "TemplateResponder", "is_japanese"]

#: The verbosity levels the templates have.
TEMPLATE_VERBOSITIES: Final = ("concise", "detailed")

_GREETING = re.compile(r"\b(hello|hi|hey|good (morning|afternoon|evening))\b")
_THANKS = re.compile(r"\b(thanks|thank you|thank|cheers)\b")
_FAREWELL = re.compile(r"\b(bye|goodbye|see you|farewell)\b")
_FLOOR = re.compile(
    r"\b(?:(\d+)\s*(?:st|nd|rd|th)?\s*(?:floor|f)|floor\s*(\d+)|(basement|b1)|(ground floor))\b"
)
_BACK_REFERENCE = re.compile(r"\b(there|it|that|this one)\b")
_PLURALS = frozenset({"toilets", "restrooms", "lockers", "stairs", "lifts", "elevators"})
_WORDS_OF_FLOORS = {"first": 1, "second": 2, "third": 3, "fourth": 4, "fifth": 5}

_JA_GREETING = re.compile(r"こんにちは|こんにちわ|こんばんは|おはよう|はじめまして|やあ")
_JA_THANKS = re.compile(r"ありがとう|ありがと|どうも|サンキュー|助かりました|感謝")
_JA_FAREWELL = re.compile(r"さようなら|さよなら|バイバイ|ばいばい|じゃあね|またね|失礼します")
_JA_FLOOR = re.compile(r"(地下)\s*(\d+)?\s*(?:階)?|(\d+)\s*(?:階|f)|([一二三四五])階")
_JA_NUMERALS = {"一": 1, "二": 2, "三": 3, "四": 4, "五": 5}
_JA_BACK_REFERENCE = re.compile(r"そこ|そちら|あそこ|それ|行き方|どうやって|どう行")
_JAPANESE = re.compile(r"[\u3040-\u30ff\u3400-\u4dbf\u4e00-\u9fff\uff66-\uff9f]")


def is_japanese(text: str) -> bool:
    """Whether ``text`` holds Japanese script (hiragana, katakana or kanji).

    Examples
    --------
    >>> is_japanese("トイレはどこですか"), is_japanese("Where are the toilets?")
    (True, False)
    """
    return _JAPANESE.search(text) is not None


def _on(floor: int) -> str:
    """ "on the 2nd floor", "on basement level 1"."""
    name = floor_name(floor)
    return f"on the {name}" if floor > 0 else f"on {name}"


def _floor_subject(floor: int) -> str:
    name = floor_name(floor)
    return f"The {name}" if floor > 0 else name[0].upper() + name[1:]


def _phrases(place: Place) -> tuple[str, ...]:
    return (place.name.lower(), *place.keywords)


def _score(place: Place, text: str, language: str = "en") -> int:
    """How specifically ``text`` names ``place``: the longest phrase of it that occurs."""
    best = 0
    for phrase in _phrases(place):
        if language == "ja":
            found = unicodedata.normalize("NFKC", phrase) in text  # no spaces between words
        else:
            # "shoes" and "shoe" both match a keyword "shoe"; whole words only.
            found = re.search(rf"\b{re.escape(phrase)}(?:e?s)?\b", text) is not None
        if found:
            best = max(best, len(phrase))
    return best


def _knowledge_by_language(
    knowledge: FacilityKnowledge | Mapping[str, FacilityKnowledge],
) -> dict[str, FacilityKnowledge]:
    if isinstance(knowledge, FacilityKnowledge):
        return {knowledge.language: knowledge}
    if not isinstance(knowledge, Mapping) or not knowledge:
        raise InvalidArgumentError(
            "knowledge must be a FacilityKnowledge or a mapping of language to one, "
            f"got {type(knowledge).__name__}"
        )
    found: dict[str, FacilityKnowledge] = {}
    for language, base in knowledge.items():
        if not isinstance(base, FacilityKnowledge):
            raise InvalidArgumentError(
                f"knowledge[{language!r}] must be a FacilityKnowledge, got {type(base).__name__}"
            )
        if base.language != language:
            raise InvalidArgumentError(
                f"knowledge[{language!r}] is written in {base.language!r}, not {language!r}"
            )
        found[language] = base
    return found


class TemplateResponder(Closable):
    """A :class:`~speechbandit.adapters.gpt.Responder` that needs no network or model.

    It answers where a shop, restaurant, toilet or exit is, what is on a
    floor, and greetings, thanks and goodbyes, from the knowledge base.
    ``"concise"`` gives the floor and the route in one sentence;
    ``"detailed"`` adds what the place offers, its hours and the
    alternatives (other toilets, other exits). A question like "how do I
    get there?" refers to the last place named in the history. A visitor
    who speaks Japanese is answered in Japanese from the Japanese knowledge
    base (if there is none, in the first language given).

    Parameters
    ----------
    knowledge : FacilityKnowledge or mapping of language to one
        The facility to answer about; by default :data:`DEMO_MALL` and
        :data:`DEMO_MALL_JA`, a small made-up mall.
    robot_name : str, optional
        How the robot introduces itself (``"Sota"``); None: "a guide robot".
    place : str, optional
        Where the robot stands, as said in a welcome (``"Sakura Mall"``);
        None: no place is named.

    Examples
    --------
    >>> from speechbandit.adapters.gpt import TemplateResponder
    >>> responder = TemplateResponder()
    >>> reply = responder.respond([], "Where are the toilets?", verbosity="concise")
    >>> reply.split(":")[0]
    'The toilets are on the 1st floor'
    >>> len(responder.respond([], "Where are the toilets?", verbosity="detailed")) > len(reply)
    True
    >>> responder.respond([("user", "Is there a bookshop?")], "How do I get there?",
    ...                   verbosity="concise").split(":")[0]
    'The bookshop is on the 2nd floor'
    >>> responder.respond([], "トイレはどこですか？", verbosity="concise")
    'トイレは1階です。右手のカフェを通り過ぎて、その通路の突き当たりです。'
    >>> responder.close()
    """

    def __init__(
        self,
        knowledge: FacilityKnowledge | Mapping[str, FacilityKnowledge] | None = None,
        *,
        robot_name: str | None = None,
        place: str | None = None,
    ) -> None:
        bases = _knowledge_by_language(
            {"en": DEMO_MALL, "ja": DEMO_MALL_JA} if knowledge is None else knowledge
        )
        for name, value in (("robot_name", robot_name), ("place", place)):
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise InvalidArgumentError(f"{name!r} must be a non-empty string, got {value!r}")
        self.languages: dict[str, FacilityKnowledge] = bases
        self.knowledge: FacilityKnowledge = bases.get("en", next(iter(bases.values())))
        self.robot_name = robot_name
        self.place = place
        self._closed = False

    def __repr__(self) -> str:
        return f"TemplateResponder({self.knowledge.name!r})"

    def close(self) -> None:
        """Refuse further replies (nothing else to release)."""
        self._closed = True

    def language_of(self, text: str) -> str:
        """The language ``text`` is answered in: ``"ja"`` for Japanese, if known, else English."""
        if is_japanese(text) and "ja" in self.languages:
            return "ja"
        return self.knowledge.language

    def find_place(self, text: str, language: str = "en") -> Place | None:
        """The place ``text`` asks for, or None; ties go to the robot's floor, then list order."""
        knowledge = self.languages.get(language, self.knowledge)
        lowered = unicodedata.normalize("NFKC", text).lower()
        best: tuple[int, int, int] | None = None
        found: Place | None = None
        for index, place in enumerate(knowledge.places):
            score = _score(place, lowered, knowledge.language)
            if not score:
                continue
            key = (score, place.floor == knowledge.robot_floor, -index)
            if best is None or key > best:
                best, found = key, place
        return found

    def find_floor(self, text: str, language: str = "en") -> int | None:
        """The floor ``text`` asks about ("2nd floor", "floor 3", "basement", "2階"), or None."""
        knowledge = self.languages.get(language, self.knowledge)
        lowered = unicodedata.normalize("NFKC", text).lower()
        if knowledge.language == "ja":
            match = _JA_FLOOR.search(lowered)
            if match is None:
                return None
            basement, depth, number, numeral = match.groups()
            if basement:
                floor = -int(depth or 1)
            else:
                floor = int(number) if number else _JA_NUMERALS[numeral]
            return floor if floor in knowledge.floors else None
        for word, value in _WORDS_OF_FLOORS.items():
            lowered = re.sub(rf"\b{word}\s+floor\b", f"{value} floor", lowered)
        match = _FLOOR.search(lowered)
        if match is None:
            return None
        number, other, basement, ground = match.groups()
        if basement:
            floor = -1
        elif ground:
            floor = 1
        else:
            floor = int(number or other)
        return floor if floor in knowledge.floors else None

    def respond(self, history: Sequence[ChatTurn], user_text: str, *, verbosity: str) -> str:
        """The templated reply to ``user_text``, ``"concise"`` or ``"detailed"``."""
        if self._closed:
            raise ClosedError("this TemplateResponder is closed", component="responder")
        turns = check_history(history)
        text = check_user_text(user_text)
        if verbosity not in TEMPLATE_VERBOSITIES:
            raise UnknownNameError(
                f"TemplateResponder has no template for verbosity {verbosity!r}; "
                "it has 'concise' and 'detailed'"
            )
        detailed = verbosity == "detailed"
        language = self.language_of(text)
        ja = language == "ja"
        lowered = unicodedata.normalize("NFKC", text).lower()
        back_reference = _JA_BACK_REFERENCE if ja else _BACK_REFERENCE
        place = self.find_place(text, language)
        if place is None and back_reference.search(lowered):
            for _, earlier in reversed(turns):
                place = self.find_place(earlier, language)
                if place is not None:
                    break
        thanks, farewell, greeting = (
            (_JA_THANKS, _JA_FAREWELL, _JA_GREETING) if ja else (_THANKS, _FAREWELL, _GREETING)
        )
        if place is not None:
            return self._route_ja(place, detailed) if ja else self._route(place, detailed)
        floor = self.find_floor(text, language)
        if floor is not None:
            return self._floor_ja(floor, detailed) if ja else self._floor(floor, detailed)
        if thanks.search(lowered) or farewell.search(lowered):
            thanked = bool(thanks.search(lowered))
            if ja:
                return self._closing_ja(detailed, thanked=thanked)
            return self._closing(detailed, thanked=thanked)
        if greeting.search(lowered):
            return self._greeting_ja(detailed) if ja else self._greeting(detailed)
        return self._unknown_ja(detailed) if ja else self._unknown(detailed)

    # -- English ---------------------------------------------------------------

    @staticmethod
    def _name(place: Place) -> str:
        """ "the shoe shop"; a proper name ("Cafe Hana") keeps no article."""
        if sum(word[:1].isupper() for word in place.name.split()) > 1:
            return place.name
        return "the " + place.name[0].lower() + place.name[1:]

    @classmethod
    def _subject(cls, place: Place) -> tuple[str, str]:
        """The place as a sentence's subject, and its verb: ("The toilets", "are")."""
        name = cls._name(place)
        verb = "are" if place.name.split()[0].lower() in _PLURALS else "is"
        return name[0].upper() + name[1:], verb

    def _others(self, place: Place, knowledge: FacilityKnowledge) -> list[Place]:
        return [
            other
            for other in knowledge.places
            if other.kind == place.kind and other is not place and place.kind in ("toilet", "exit")
        ]

    def _route(self, place: Place, detailed: bool) -> str:
        subject, verb = self._subject(place)
        if not detailed:
            return f"{subject} {verb} {_on(place.floor)}: {place.directions}."
        sentences = [f"{subject} {verb} {_on(place.floor)}.", f"From here, {place.directions}."]
        if place.details:
            sentences.append(place.details[0].upper() + place.details[1:] + ".")
        if place.hours:
            sentences.append(f"{'They are' if verb == 'are' else 'It is'} open {place.hours}.")
        others = self._others(place, self.knowledge)
        if others and place.kind == "toilet":
            floors = sorted({o.floor for o in others})
            sentences.append(f"There are also toilets {' and '.join(_on(f) for f in floors)}.")
        elif others:
            listed = " and ".join(f"{self._name(o)} {_on(o.floor)}" for o in others)
            sentences.append(f"You can also use {listed}.")
        return " ".join(sentences)

    def _floor(self, floor: int, detailed: bool) -> str:
        summary = self.knowledge.floors[floor]
        if not detailed:
            return f"{_floor_subject(floor)} has {summary}."
        sentences = [f"{_floor_subject(floor)} has {summary}."]
        for place in self.knowledge.on_floor(floor):
            subject, verb = self._subject(place)
            line = f"{subject} {verb} there: {place.directions}"
            if place.hours:
                line += f", open {place.hours}"
            sentences.append(line + ".")
        return " ".join(sentences)

    def _closing(self, detailed: bool, *, thanked: bool) -> str:
        opening = "You're welcome!" if thanked else "Goodbye!"
        if not detailed:
            return f"{opening} Have a nice day."
        visit = f"your time at {self.place}" if self.place else "your visit"
        return (
            f"{opening} I hope you enjoy {visit}. If you need anything "
            "else, come back to me or ask at the information desk. Have a nice day, goodbye!"
        )

    def _greeting(self, detailed: bool) -> str:
        if not detailed:
            return "Hello! Where would you like to go?"
        welcome = f"Hello, welcome to {self.place}!" if self.place else "Hello, and welcome!"
        who = (
            f"I am {self.robot_name}, the guide robot."
            if self.robot_name
            else "I am a guide robot."
        )
        return (
            f"{welcome} {who} I can tell you "
            "where the shops, restaurants, toilets and exits are, and what is on each floor. "
            "For example, ask me where the bookshop is. Where would you like to go?"
        )

    def _unknown(self, detailed: bool) -> str:
        if not detailed:
            return "Sorry, I don't know that. The information desk straight ahead can help."
        return (
            "Sorry, I don't know about that. I know where the shops, restaurants, toilets and "
            "exits are and what is on each floor, so you could ask me, for example, where the "
            "food court is. For anything else, the staff at the information desk, straight "
            "ahead in the middle of the hall, will be glad to help."
        )

    # -- Japanese --------------------------------------------------------------

    def _route_ja(self, place: Place, detailed: bool) -> str:
        knowledge = self.languages["ja"]
        where = floor_name(place.floor, "ja")
        if not detailed:
            return f"{place.name}は{where}です。{place.directions}。"
        sentences = [f"{place.name}は{where}にあります。", f"ここからは、{place.directions}。"]
        if place.details:
            sentences.append(f"{place.details}。")
        if place.hours:
            sentences.append(f"営業時間は{place.hours}です。")
        others = self._others(place, knowledge)
        if others and place.kind == "toilet":
            floors = sorted({o.floor for o in others})
            sentences.append(
                f"トイレは{'と'.join(floor_name(f, 'ja') for f in floors)}にもあります。"
            )
        elif others:
            listed = "と".join(f"{floor_name(o.floor, 'ja')}の{o.name}" for o in others)
            sentences.append(f"{listed}もご利用いただけます。")
        return "".join(sentences)

    def _floor_ja(self, floor: int, detailed: bool) -> str:
        knowledge = self.languages["ja"]
        first = f"{floor_name(floor, 'ja')}には{knowledge.floors[floor]}があります。"
        if not detailed:
            return first
        sentences = [first]
        for place in knowledge.on_floor(floor):
            line = f"{place.name}へは、{place.directions}"
            if place.hours:
                line += f"（営業時間は{place.hours}）"
            sentences.append(line + "。")
        return "".join(sentences)

    def _closing_ja(self, detailed: bool, *, thanked: bool) -> str:
        opening = "どういたしまして！" if thanked else "さようなら！"
        if not detailed:
            return f"{opening}よい一日をお過ごしください。"
        visit = f"{self.place}でのお時間" if self.place else "お買い物"
        return (
            f"{opening}{visit}をお楽しみください。ほかにご用があれば、またいつでも声をかけて"
            "ください。総合案内所でもおたずねいただけます。よい一日を、さようなら！"
        )

    def _greeting_ja(self, detailed: bool) -> str:
        if not detailed:
            return "こんにちは！どちらへ行かれますか？"
        welcome = (
            f"こんにちは、{self.place}へようこそ！" if self.place else "こんにちは、ようこそ！"
        )
        who = (
            f"わたしは案内ロボットの{self.robot_name}です。"
            if self.robot_name
            else "わたしは案内ロボットです。"
        )
        return (
            f"{welcome}{who}お店やレストラン、トイレ、出口の場所と、各階に何があるかを"
            "ご案内できます。たとえば、本屋の場所を聞いてみてください。どちらへ行かれますか？"
        )

    def _unknown_ja(self, detailed: bool) -> str:
        if not detailed:
            return "すみません、それはわかりません。正面の総合案内所でおたずねください。"
        return (
            "すみません、それについてはわかりません。わたしはお店やレストラン、トイレ、出口の場所と、"
            "各階に何があるかを知っています。たとえば、フードコートの場所を聞いてみてください。"
            "そのほかのことは、まっすぐ進んだホール中央の総合案内所のスタッフがお手伝いします。"
        )
