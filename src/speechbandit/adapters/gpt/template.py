"""TemplateResponder: offline route answers from the knowledge base, concise or detailed."""

from __future__ import annotations

import re
from collections.abc import Sequence
from types import TracebackType
from typing import Final

from ...errors import InvalidArgumentError
from .errors import ResponderClosedError, UnknownVerbosityError
from .knowledge import DEMO_MALL, FacilityKnowledge, Place, floor_name
from .responder import Turn, check_history, check_user_text

__all__ = ["TEMPLATE_VERBOSITIES", "TemplateResponder"]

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


def _on(floor: int) -> str:
    """ "on the 2nd floor", "on basement level 1"."""
    name = floor_name(floor)
    return f"on the {name}" if floor > 0 else f"on {name}"


def _floor_subject(floor: int) -> str:
    name = floor_name(floor)
    return f"The {name}" if floor > 0 else name[0].upper() + name[1:]


def _phrases(place: Place) -> tuple[str, ...]:
    return (place.name.lower(), *place.keywords)


def _score(place: Place, text: str) -> int:
    """How specifically ``text`` names ``place``: the longest phrase of it that occurs."""
    best = 0
    for phrase in _phrases(place):
        # "shoes" and "shoe" both match a keyword "shoe"; whole words only.
        if re.search(rf"\b{re.escape(phrase)}(?:e?s)?\b", text):
            best = max(best, len(phrase))
    return best


class TemplateResponder:
    """A :class:`~speechbandit.adapters.gpt.Responder` that needs no network or model.

    It answers where a shop, restaurant, toilet or exit is, what is on a
    floor, and greetings, thanks and goodbyes, in English, from the
    knowledge base. ``"concise"`` gives the floor and the route in one
    sentence; ``"detailed"`` adds what the place offers, its hours and the
    alternatives (other toilets, other exits). A question like "how do I
    get there?" refers to the last place named in the history.

    Parameters
    ----------
    knowledge : FacilityKnowledge, default DEMO_MALL
        The facility to answer about.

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
    >>> responder.close()
    """

    def __init__(self, knowledge: FacilityKnowledge = DEMO_MALL) -> None:
        if not isinstance(knowledge, FacilityKnowledge):
            raise InvalidArgumentError(
                f"knowledge must be a FacilityKnowledge, got {type(knowledge).__name__}"
            )
        self.knowledge = knowledge
        self._closed = False

    def __repr__(self) -> str:
        return f"TemplateResponder({self.knowledge.name!r})"

    def __enter__(self) -> TemplateResponder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Refuse further replies (nothing else to release)."""
        self._closed = True

    def find_place(self, text: str) -> Place | None:
        """The place ``text`` asks for, or None; ties go to the robot's floor, then list order."""
        lowered = text.lower()
        best: tuple[int, int, int] | None = None
        found: Place | None = None
        for index, place in enumerate(self.knowledge.places):
            score = _score(place, lowered)
            if not score:
                continue
            key = (score, place.floor == self.knowledge.robot_floor, -index)
            if best is None or key > best:
                best, found = key, place
        return found

    def find_floor(self, text: str) -> int | None:
        """The floor ``text`` asks about ("2nd floor", "floor 3", "basement"), or None."""
        lowered = text.lower()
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
        return floor if floor in self.knowledge.floors else None

    def respond(self, history: Sequence[Turn], user_text: str, *, verbosity: str) -> str:
        """The templated reply to ``user_text``, ``"concise"`` or ``"detailed"``."""
        if self._closed:
            raise ResponderClosedError("this TemplateResponder is closed")
        turns = check_history(history)
        text = check_user_text(user_text)
        if verbosity not in TEMPLATE_VERBOSITIES:
            raise UnknownVerbosityError(
                f"TemplateResponder has no template for verbosity {verbosity!r}; "
                "it has 'concise' and 'detailed'"
            )
        detailed = verbosity == "detailed"
        lowered = text.lower()
        place = self.find_place(text)
        if place is None and _BACK_REFERENCE.search(lowered):
            for _, earlier in reversed(turns):
                place = self.find_place(earlier)
                if place is not None:
                    break
        if place is not None:
            return self._route(place, detailed)
        floor = self.find_floor(text)
        if floor is not None:
            return self._floor(floor, detailed)
        if _THANKS.search(lowered) or _FAREWELL.search(lowered):
            return self._closing(detailed, thanked=bool(_THANKS.search(lowered)))
        if _GREETING.search(lowered):
            return self._greeting(detailed)
        return self._unknown(detailed)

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

    def _route(self, place: Place, detailed: bool) -> str:
        subject, verb = self._subject(place)
        if not detailed:
            return f"{subject} {verb} {_on(place.floor)}: {place.directions}."
        sentences = [f"{subject} {verb} {_on(place.floor)}.", f"From here, {place.directions}."]
        if place.details:
            sentences.append(place.details[0].upper() + place.details[1:] + ".")
        if place.hours:
            sentences.append(f"{'They are' if verb == 'are' else 'It is'} open {place.hours}.")
        others = [
            other
            for other in self.knowledge.places
            if other.kind == place.kind and other is not place and place.kind in ("toilet", "exit")
        ]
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
        return (
            f"{opening} I hope you enjoy your time at {self.knowledge.name}. If you need anything "
            "else, come back to me or ask at the information desk. Have a nice day, goodbye!"
        )

    def _greeting(self, detailed: bool) -> str:
        if not detailed:
            return "Hello! Where would you like to go?"
        return (
            f"Hello, welcome to {self.knowledge.name}! I am Sota, the guide robot. I can tell you "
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
