"""The ask-direction detector on real route questions (English, Japanese) and on other talk."""

from __future__ import annotations

import pytest

from speechbandit import AskDirectionDetector, ContextSource, InvalidArgumentError

ROUTE_QUESTIONS = [
    "Excuse me, where is the toilet?",
    "Where's the nearest ATM?",
    "where are the elevators",
    "How do I get to the station from here?",
    "How can I get to Gate 3?",
    "Could you tell me how to get to the food court?",
    "Which floor is the Uniqlo on?",
    "Which way to the parking lot?",
    "Can you give me directions to the cinema?",
    "I'm looking for a pharmacy.",
    "Is there a convenience store near here?",
    "WHERE CAN I FIND THE INFORMATION DESK",
    "Show me the way to the exit, please",
    "すみません、トイレはどこですか？",
    "駅への行き方を教えてください",
    "エレベーターはどこにありますか",
    "ユニクロは何階ですか",
    "フードコートに行きたいんですが、どう行けばいいですか",
    "駐車場はどちらですか",
    "ＡＴＭはどこ？",  # full-width letters
    "この近くにコンビニはありますか",
    "出口までの道を教えて",
    "薬局を探しています",
]

OTHER_TALK = [
    "Hello!",
    "What's your name?",
    "How are you today?",
    "Thank you, bye!",
    "Where are you from?",
    "Where did you come from, robot?",
    "Can you dance?",
    "What can you do?",
    "I am just looking around.",
    "こんにちは",
    "お名前は？",
    "今日はいい天気ですね",
    "どこから来たの？",
    "ありがとう、またね",
    "何ができるの？",
    "かわいいロボットですね",
]


@pytest.mark.parametrize("utterance", ROUTE_QUESTIONS)
def test_route_questions_are_detected(utterance: str) -> None:
    assert AskDirectionDetector().context(utterance) == {"ask_direction": "yes"}


@pytest.mark.parametrize("utterance", OTHER_TALK)
def test_other_talk_is_not_a_route_question(utterance: str) -> None:
    assert AskDirectionDetector().context(utterance) == {"ask_direction": "no"}


def test_before_the_visitor_speaks_nothing_is_known() -> None:
    detector = AskDirectionDetector()
    assert isinstance(detector, ContextSource)
    assert detector.context() == {} == detector.context(None)
    assert detector.context("   ") == {}


def test_the_detector_answers_in_the_spec_levels_and_feeds_a_policy() -> None:
    from speechbandit import SPEECH_ARMS, LogisticThompson

    policy = LogisticThompson(SPEECH_ARMS, seed=1)
    detector = AskDirectionDetector()
    context = {"crowd": "no", **detector.context("Where is the station?")}
    policy.update(policy.select(context), 1.0, context=context)


def test_custom_variable_levels_and_patterns() -> None:
    detector = AskDirectionDetector("route", ("false", "true"), patterns=[r"\bstation\b"])
    assert detector.context("the station, please") == {"route": "true"}
    assert detector.context("hello") == {"route": "false"}
    assert detector.asks_direction("Where is it?")


@pytest.mark.parametrize(
    "kwargs",
    [
        {"variable": "not a name"},
        {"levels": ("no",)},
        {"levels": ("no", "")},
        {"patterns": ["("]},
        {"patterns": [""]},
    ],
)
def test_bad_configuration_is_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(InvalidArgumentError):
        AskDirectionDetector(**kwargs)  # type: ignore[arg-type]


def test_an_utterance_must_be_text() -> None:
    with pytest.raises(InvalidArgumentError):
        AskDirectionDetector().context(3)  # type: ignore[arg-type]
