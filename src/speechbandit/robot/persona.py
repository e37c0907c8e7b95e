"""Who the robot is: its name, where it stands, its greeting and farewell, what it knows.

A :class:`Persona` holds everything a deployment says about itself, in
English and Japanese: the proximity greeting (R1) per verbosity, the
farewell, and the knowledge base of the template responder
(:meth:`Persona.responder`). The default, :data:`NEUTRAL_PERSONA`, is "a
guide robot" that names no robot and no place; :data:`SOTA_PERSONA` is the
field study's Sota in its (made-up) mall. robot.toml's ``[persona]`` table
builds one (docs/robot.md).

Examples
--------
>>> NEUTRAL_PERSONA.greeting("concise")
'Hello! Can I help you?'
>>> SOTA_PERSONA.greeting("detailed").split(".")[0]
'Hello, and welcome! I am Sota, the guide robot of Sakura Mall'
>>> SOTA_PERSONA.greeting("concise", language="ja")
'こんにちは！何かお探しですか？'
>>> SOTA_PERSONA.responder().respond([], "Good morning", verbosity="detailed").split("!")[0]
'Hello, welcome to Sakura Mall'
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

import attrs

from ..adapters.gpt.knowledge import DEMO_MALL, DEMO_MALL_JA, LANGUAGES, FacilityKnowledge
from ..checks import check_choice
from ..errors import InvalidArgumentError

__all__ = ["NEUTRAL_PERSONA", "SOTA_PERSONA", "Persona"]

#: ``knowledge`` not given: the demo mall's, for a persona that names no other place.
_UNSET: Final[Mapping[str, FacilityKnowledge]] = MappingProxyType({})
#: A persona of another place, given no knowledge base (``attrs.evolve`` keeps it so).
_NO_KNOWLEDGE: Final[Mapping[str, FacilityKnowledge]] = MappingProxyType({})

#: The verbosity levels a greeting is written for.
VERBOSITIES: Final = ("concise", "detailed")


def _default_greetings(name: str | None, place: str | None) -> dict[str, dict[str, str]]:
    who = f"I am {name}, the guide robot" if name else "I am a guide robot"
    where = f" of {place}" if place else ""
    ja_who = f"案内ロボットの{name}です" if name else "案内ロボットです"
    ja_where = f"{place}の" if place else ""
    return {
        "en": {
            "concise": "Hello! Can I help you?",
            "detailed": (
                f"Hello, and welcome! {who}{where}. I can tell you where the shops, "
                "restaurants, toilets and exits are. What are you looking for today?"
            ),
        },
        "ja": {
            "concise": "こんにちは！何かお探しですか？",
            "detailed": (
                f"こんにちは、ようこそ！わたしは{ja_where}{ja_who}。お店やレストラン、トイレ、"
                "出口の場所をご案内できます。今日は何をお探しですか？"
            ),
        },
    }


def _default_farewells() -> dict[str, str]:
    return {
        "en": "Thank you for talking with me. Goodbye!",
        "ja": "ありがとうございました。さようなら！",
    }


def _optional_name(instance: object, attribute: attrs.Attribute[Any], value: object) -> None:
    if value is not None and (not isinstance(value, str) or not value.strip()):
        raise InvalidArgumentError(f"{attribute.name!r} must be a non-empty string, got {value!r}")


def _language(instance: object, attribute: attrs.Attribute[Any], value: object) -> None:
    check_choice(attribute.name, value, LANGUAGES)


def _check_texts(name: str, value: object, keys: tuple[str, ...] | None) -> None:
    if not isinstance(value, Mapping):
        raise InvalidArgumentError(f"{name!r} must be a mapping, got {value!r}")
    for key, text in value.items():
        if keys is not None and key not in keys:
            raise InvalidArgumentError(f"{name}[{key!r}]: must be one of {', '.join(keys)}")
        if not isinstance(text, str) or not text.strip():
            raise InvalidArgumentError(f"{name}[{key!r}] must be a non-empty string, got {text!r}")


@attrs.frozen
class Persona:
    """The robot's name, place, greeting, farewell and knowledge base, per language.

    Parameters
    ----------
    name : str, optional
        The robot's name (``"Sota"``); None: it is "a guide robot".
    place : str, optional
        Where it stands, as said to visitors (``"Sakura Mall"``); None: no place is named.
    language : {"en", "ja"}
        The language of the greeting (a visitor's first words set the replies' language).
    greetings : mapping, optional
        Language -> verbosity -> the proximity greeting (R1); missing
        entries come from the neutral texts with ``name`` and ``place``.
    farewells : mapping, optional
        Language -> what the robot says when an encounter ends by itself.
    knowledge : mapping of language to FacilityKnowledge, optional
        What the template responder answers from. By default the made-up
        :data:`~speechbandit.adapters.gpt.DEMO_MALL` in both languages, but
        only for a persona that names no place or names that mall: ``place``
        and ``knowledge`` are set independently, and a robot that says it
        stands somewhere else never gives the mall's directions. Such a
        persona has no knowledge base until one is given, and
        :meth:`responder` says so (give ``knowledge``, or the robot a
        responder of its own).
    """

    name: str | None = attrs.field(default=None, validator=_optional_name)
    place: str | None = attrs.field(default=None, validator=_optional_name)
    language: str = attrs.field(default="en", validator=_language)
    greetings: Mapping[str, Mapping[str, str]] = attrs.field(factory=dict, hash=False)
    farewells: Mapping[str, str] = attrs.field(factory=dict, hash=False)
    knowledge: Mapping[str, FacilityKnowledge] = attrs.field(default=_UNSET, hash=False)

    def __attrs_post_init__(self) -> None:
        if not isinstance(self.greetings, Mapping):
            raise InvalidArgumentError(f"'greetings' must be a mapping, got {self.greetings!r}")
        for language, texts in self.greetings.items():
            check_choice("greetings' language", language, LANGUAGES)
            _check_texts(f"greetings[{language!r}]", texts, VERBOSITIES)
        _check_texts("farewells", self.farewells, LANGUAGES)
        if self.knowledge is _UNSET:
            mall = self.place is None or self.place in (DEMO_MALL.name, DEMO_MALL_JA.name)
            # Another place's robot never gives the made-up mall's directions.
            chosen = {"en": DEMO_MALL, "ja": DEMO_MALL_JA} if mall else _NO_KNOWLEDGE
            object.__setattr__(self, "knowledge", chosen)
        elif self.knowledge is not _NO_KNOWLEDGE and (
            not isinstance(self.knowledge, Mapping) or not self.knowledge
        ):
            raise InvalidArgumentError("'knowledge' must map a language to a FacilityKnowledge")
        for language, base in self.knowledge.items():
            check_choice("knowledge's language", language, LANGUAGES)
            if not isinstance(base, FacilityKnowledge) or base.language != language:
                raise InvalidArgumentError(
                    f"knowledge[{language!r}] must be a FacilityKnowledge written in {language!r}"
                )
        # Fill in the neutral texts where none are given, so every lookup succeeds.
        merged = _default_greetings(self.name, self.place)
        for language, texts in self.greetings.items():
            merged[language] = {**merged[language], **texts}
        object.__setattr__(self, "greetings", merged)
        object.__setattr__(self, "farewells", {**_default_farewells(), **self.farewells})

    def greeting(self, verbosity: str | None, *, language: str | None = None) -> str:
        """The proximity greeting (R1) at ``verbosity`` (concise if it has none)."""
        texts = self.greetings[language or self.language]
        return texts.get(verbosity or "concise", texts["concise"])

    def farewell(self, *, language: str | None = None) -> str:
        """What the robot says when an encounter ends without the visitor's goodbye."""
        return self.farewells[language or self.language]

    def responder(self) -> Any:
        """A :class:`~speechbandit.adapters.gpt.TemplateResponder` speaking as this persona.

        Raises
        ------
        InvalidArgumentError
            The persona names a place of its own and was given no knowledge base.
        """
        from ..adapters.gpt import TemplateResponder

        if not self.knowledge:
            raise InvalidArgumentError(
                f"Persona(place={self.place!r}) has no knowledge base: the template responder "
                f"would give the directions of the made-up {DEMO_MALL.name}; give "
                f"knowledge={{'en': FacilityKnowledge(name={self.place!r}, ...)}} "
                f"(speechbandit.adapters.gpt), or the robot a responder of its own"
            )
        return TemplateResponder(dict(self.knowledge), robot_name=self.name, place=self.place)


#: The default: a guide robot that names neither itself nor its place.
NEUTRAL_PERSONA: Final = Persona()

#: The field study's robot: Sota, the guide robot of a (made-up) mall.
SOTA_PERSONA: Final = Persona(name="Sota", place="Sakura Mall")
