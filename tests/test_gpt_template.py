"""TemplateResponder, the knowledge base and the verbosity instruction tables."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, NamedArm
from speechbandit.adapters.gpt import (
    DEMO_MALL,
    DEMO_MALL_JA,
    STUDY_INSTRUCTIONS,
    FacilityKnowledge,
    Place,
    Responder,
    TemplateResponder,
    VerbosityInstructions,
    check_history,
    floor_name,
    system_context,
)
from speechbandit.adapters.gpt.template import is_japanese
from speechbandit.errors import ClosedError, UnknownNameError

ROUTE_QUESTIONS = [
    ("Where are the toilets?", "Toilets"),
    ("I need a restroom, please", "Toilets"),
    ("Where is the shoe shop?", "Shoe shop"),
    ("Where can I buy sneakers?", "Shoe shop"),
    ("How do I get to the train station?", "North exit"),
    ("Where is the exit?", "Main exit"),
    ("Where can I eat ramen?", "Food court"),
    ("Is there a supermarket?", "Supermarket"),
    ("where can I park my car", "Car park"),
    ("Where is Cafe Hana?", "Cafe Hana"),
]


def test_the_study_texts_are_the_english_default() -> None:
    """The default instructions are the paper's texts, word for word."""
    instructions = VerbosityInstructions()
    assert instructions["concise"] == (
        "Respond in short, concise sentences. "
        "Focus on the key points and avoid unnecessary elaboration."
    )
    assert instructions["detailed"] == (
        "Respond in longer, more detailed prose. "
        "Include concrete examples and supplementary explanations."
    )
    assert [instructions.for_arm(arm) for arm in SPEECH_ARMS[:2]] == [
        instructions["concise"],
        instructions["detailed"],
    ]
    assert dict(VerbosityInstructions(language="ja")) == STUDY_INSTRUCTIONS["ja"]


def test_instruction_tables_validate_and_copy() -> None:
    """Custom tables are copied; blank levels or texts and unknown languages are refused."""
    texts = {"terse": "One sentence."}
    table = VerbosityInstructions(texts, language="en")
    texts["terse"] = "changed"
    assert table["terse"] == "One sentence." and "terse" in table and len(table) == 1
    assert table.get("chatty") is None
    assert table == VerbosityInstructions({"terse": "One sentence."})
    assert hash(table) == hash(VerbosityInstructions({"terse": "One sentence."}))
    with pytest.raises(UnknownNameError, match="terse"):
        table["concise"]
    with pytest.raises(UnknownNameError, match="not a SpeechArm"):
        table.for_arm(NamedArm("x"))
    for bad in ({}, {"": "x"}, {"a": ""}, {"a": 3}, ["concise"]):
        with pytest.raises(InvalidArgumentError):
            VerbosityInstructions(bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="'fr'"):
        VerbosityInstructions(language="fr")


@pytest.mark.parametrize(("question", "place"), ROUTE_QUESTIONS)
def test_route_questions_find_the_place(question: str, place: str) -> None:
    """Each route question names the right place, its floor and its route, at both verbosities."""
    responder = TemplateResponder()
    expected = DEMO_MALL.place(place)
    assert responder.find_place(question) == expected
    for verbosity in ("concise", "detailed"):
        reply = responder.respond([], question, verbosity=verbosity)
        assert floor_name(expected.floor) in reply and expected.directions in reply


@pytest.mark.parametrize(("question", "place"), ROUTE_QUESTIONS)
def test_detailed_says_more_than_concise(question: str, place: str) -> None:
    """The detailed answer starts like the concise one's facts and is clearly longer."""
    responder = TemplateResponder()
    concise = responder.respond([], question, verbosity="concise")
    detailed = responder.respond([], question, verbosity="detailed")
    assert concise.count(".") <= 2 < detailed.count(".")
    assert len(detailed) > 1.5 * len(concise)
    facts = DEMO_MALL.place(place)
    if facts.details:
        assert facts.details[1:] in detailed and facts.details[1:] not in concise


def test_ties_go_to_the_robots_floor_and_alternatives_are_named() -> None:
    """Two toilets match: the robot's floor wins, and the detailed answer names the other."""
    responder = TemplateResponder()
    assert responder.find_place("toilet").floor == DEMO_MALL.robot_floor
    assert responder.find_place("toilets on the 2nd floor").floor == 2
    detailed = responder.respond([], "toilet?", verbosity="detailed")
    assert "also toilets on the 2nd floor" in detailed


def test_floor_questions_list_the_floor() -> None:
    """A floor question gives its summary; detailed lists every place there."""
    responder = TemplateResponder()
    for text, floor in (("What is on the second floor?", 2), ("floor 3?", 3), ("basement", -1)):
        assert responder.find_floor(text) == floor
        concise = responder.respond([], text, verbosity="concise")
        assert DEMO_MALL.floors[floor] in concise
        detailed = responder.respond([], text, verbosity="detailed")
        assert all(p.directions in detailed for p in DEMO_MALL.on_floor(floor))
    assert responder.find_floor("the 9th floor") is None


def test_follow_up_questions_use_the_history() -> None:
    """'How do I get there?' answers for the last place named in the history."""
    responder = TemplateResponder()
    history = [
        ("user", "Is there a bookshop?"),
        ("assistant", "Yes, the bookshop is on the 2nd floor."),
        ("user", "And a cafe?"),
        ("assistant", "Cafe Hana is on the 1st floor."),
    ]
    reply = responder.respond(history, "How do I get there?", verbosity="concise")
    assert DEMO_MALL.place("Cafe Hana").directions in reply
    no_place = responder.respond([], "How do I get there?", verbosity="concise")
    assert no_place.startswith("Sorry")


def test_greetings_thanks_and_goodbyes_close_the_conversation() -> None:
    """Hello, thanks and bye get the greeting and closing routines, both verbosities."""
    responder = TemplateResponder()
    assert responder.respond([], "Hello!", verbosity="concise").endswith("go?")
    neutral = responder.respond([], "Good morning", verbosity="detailed")
    assert "I am a guide robot" in neutral and "Sota" not in neutral
    sota = TemplateResponder(robot_name="Sota", place="Sakura Mall")
    assert "welcome to Sakura Mall! I am Sota" in sota.respond([], "Hi", verbosity="detailed")
    assert responder.respond([], "Thank you!", verbosity="concise").startswith("You're welcome")
    assert "goodbye" in responder.respond([], "Bye bye", verbosity="detailed").lower()
    assert responder.respond([], "What's the weather?", verbosity="concise").startswith("Sorry")


def test_bad_calls_and_closing() -> None:
    """Unknown verbosity, bad history or text raise; after close() respond raises."""
    with TemplateResponder() as responder:
        assert isinstance(responder, Responder)
        with pytest.raises(UnknownNameError, match="'medium'"):
            responder.respond([], "toilet", verbosity="medium")
        with pytest.raises(InvalidArgumentError):
            responder.respond([("visitor", "hi")], "toilet", verbosity="concise")  # type: ignore[list-item]
        with pytest.raises(InvalidArgumentError):
            responder.respond([], " ", verbosity="concise")
    with pytest.raises(ClosedError):
        responder.respond([], "toilet", verbosity="concise")
    with pytest.raises(InvalidArgumentError):
        TemplateResponder("Sakura Mall")  # type: ignore[arg-type]


@given(st.text(max_size=60), st.sampled_from(["concise", "detailed"]))
def test_any_text_gets_a_sentence(text: str, verbosity: str) -> None:
    """Any non-blank text gets a non-empty reply ending in punctuation, never an exception."""
    if not text.strip():
        return
    reply = TemplateResponder().respond([("user", "hi")], text, verbosity=verbosity)
    assert reply and reply[-1] in ".!?。！？"


def test_history_must_be_role_text_pairs() -> None:
    """check_history accepts user/assistant pairs and names the bad turn otherwise."""
    assert check_history([["user", "a"]]) == (("user", "a"),)
    with pytest.raises(InvalidArgumentError, match="turn 1"):
        check_history([("user", "a"), ("assistant", "b", "c")])
    with pytest.raises(InvalidArgumentError, match="sequence"):
        check_history({"user": "a"})


def test_knowledge_base_validation() -> None:
    """Duplicate names, unknown floors or kinds and bad fields raise InvalidArgumentError."""
    toilet = Place("Toilets", "toilet", 1, "left")
    base = {"name": "M", "robot_location": "door", "robot_floor": 1, "floors": {1: "all"}}
    assert FacilityKnowledge(**base, places=[toilet]).place("toilets") == toilet
    bad_knowledge = [
        {"places": [toilet, Place("toilets", "toilet", 1, "right")]},
        {"places": [Place("Roof", "shop", 5, "up")]},
        {"places": ["Toilets"]},
        {"places": [], "floors": {}},
        {"places": [], "floors": {0: "ground"}},
        {"places": [], "floors": {1: ""}},
        {"places": [], "robot_floor": 2},
        {"places": [], "floors": [(1, "all")]},
    ]
    for change in bad_knowledge:
        with pytest.raises(InvalidArgumentError):
            FacilityKnowledge(**{**base, **change})  # type: ignore[arg-type]
    for args in (
        ("", "shop", 1, "left"),
        ("Shop", "bank", 1, "left"),
        ("Shop", "shop", 0, "left"),
        ("Shop", "shop", 1.0, "left"),
        ("Shop", "shop", 1, ""),
    ):
        with pytest.raises(InvalidArgumentError):
            Place(*args)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        Place("Shop", "shop", 1, "left", keywords="shoes")
    with pytest.raises(InvalidArgumentError):
        Place("Shop", "shop", 1, "left", hours=None)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="no place"):
        DEMO_MALL.place("Bank")


def test_floor_names_and_system_context() -> None:
    """Floors read as ordinals; the system text is persona, knowledge, then the instruction."""
    assert [floor_name(n) for n in (1, 2, 3, 4, 11, 12, 21, 22, -2)] == [
        "1st floor",
        "2nd floor",
        "3rd floor",
        "4th floor",
        "11th floor",
        "12th floor",
        "21st floor",
        "22nd floor",
        "basement level 2",
    ]
    text = system_context("You guide {facility}.", DEMO_MALL, "Be brief.")
    assert text.split("\n\n") == ["You guide Sakura Mall.", DEMO_MALL.as_text(), "Be brief."]
    assert all(place.name in DEMO_MALL.as_text() for place in DEMO_MALL.places)


JAPANESE_ROUTE_QUESTIONS = [
    ("トイレはどこですか？", "トイレ"),
    ("お手洗いはどこにありますか", "トイレ"),
    ("本屋さんはありますか？", "本屋"),
    ("靴を買いたいのですが", "靴屋"),
    ("駐車場への行き方を教えてください", "駐車場"),
    ("駅に行きたいです", "北出口"),
    ("コーヒーが飲みたいな", "カフェ・ハナ"),
    ("お昼ご飯を食べるところはありますか", "フードコート"),
    ("2階のトイレはどこ？", "2階のトイレ"),
]


@pytest.mark.parametrize(("question", "place"), JAPANESE_ROUTE_QUESTIONS)
def test_japanese_route_questions_are_answered_in_japanese(question: str, place: str) -> None:
    """A visitor who asks in Japanese gets the Japanese place, floor and route, both verbosities."""
    responder = TemplateResponder()
    assert responder.language_of(question) == "ja"
    expected = DEMO_MALL_JA.place(place)
    assert responder.find_place(question, "ja") == expected
    concise = responder.respond([], question, verbosity="concise")
    detailed = responder.respond([], question, verbosity="detailed")
    for reply in (concise, detailed):
        assert floor_name(expected.floor, "ja") in reply and expected.directions in reply
        assert is_japanese(reply) and not any(c.isascii() and c.isalpha() for c in reply)
    assert len(detailed) > len(concise)


def test_japanese_small_talk_floors_and_follow_ups() -> None:
    """Greetings, thanks, floors, 'how do I get there' and unknowns, in Japanese."""
    responder = TemplateResponder(robot_name="Sota", place="さくらモール")
    assert (
        responder.respond([], "こんにちは！", verbosity="concise")
        == "こんにちは！どちらへ行かれますか？"
    )
    assert "案内ロボットのSota" in responder.respond([], "はじめまして", verbosity="detailed")
    assert responder.respond([], "ありがとうございました", verbosity="concise").startswith(
        "どういたしまして"
    )
    assert responder.respond([], "じゃあね、バイバイ", verbosity="concise").startswith("さようなら")
    assert DEMO_MALL_JA.floors[3] in responder.respond(
        [], "3階には何がありますか", verbosity="concise"
    )
    assert DEMO_MALL_JA.floors[-1] in responder.respond(
        [], "地下には何がある？", verbosity="concise"
    )
    history = [("user", "本屋はありますか"), ("assistant", "本屋は2階です。")]
    follow_up = responder.respond(
        history, "そこへはどうやって行けばいいですか", verbosity="concise"
    )
    assert DEMO_MALL_JA.place("本屋").directions in follow_up
    assert responder.respond([], "今日の天気は？", verbosity="concise").startswith("すみません")
    # English stays English, and a responder without Japanese knowledge answers in English.
    assert responder.respond([], "Where is the bookshop?", verbosity="concise").startswith("The")
    english_only = TemplateResponder(DEMO_MALL)
    assert english_only.respond([], "トイレ", verbosity="concise").startswith("Sorry")
    with pytest.raises(InvalidArgumentError, match="written in 'en'"):
        TemplateResponder({"ja": DEMO_MALL})
    assert floor_name(-2, "ja") == "地下2階" and floor_name(3, "ja") == "3階"
