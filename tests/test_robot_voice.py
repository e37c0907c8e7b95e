"""Any robot: a Voice instead of a synthesizer, a persona, context sources, silence per phase."""

from __future__ import annotations

import threading
from collections.abc import Iterator, Mapping
from pathlib import Path

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.adapters.espeak import EspeakTTS
from speechbandit.adapters.gpt import DEMO_MALL, DEMO_MALL_JA, TemplateResponder
from speechbandit.adapters.sota import SotaDriver, SotaEmulator
from speechbandit.errors import InvalidArgumentError
from speechbandit.ledger import interactions
from speechbandit.robot import (
    SOTA_PERSONA,
    Arrival,
    ContextSource,
    EndOfInput,
    Persona,
    Rating,
    RecordedReward,
    Robot,
    RobotTurn,
    SilenceTimeouts,
    SotaVoice,
    Speech,
    SynthesizerVoice,
    UndecidedError,
    Utterance,
    Voice,
    WavDirectory,
)
from speechbandit.robot.listener import Event


@pytest.fixture
def learner(tmp_path: Path) -> Iterator[Learner]:
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=1, seed=2)
    with Learner.open(tmp_path / "robot.db", policy, learn_from="R_u") as opened:
        yield opened


def test_a_function_voice_gets_every_turn_with_the_arms_rate_and_verbosity(
    learner: Learner,
) -> None:
    """A plain function is a voice: it hears each robot turn's text, rate and verbosity."""
    heard: list[RobotTurn] = []
    robot = Robot(learner, voice=heard.append)
    with robot.begin() as encounter:
        encounter.greet()
        encounter.hear("Where are the toilets?")
    arm = encounter.arm
    assert [t.text for t in heard] == [t.text for t in encounter.turns if t.speaker == "robot"]
    assert {(t.rate, t.verbosity, t.speaking_rate) for t in heard} == {
        (arm.rate, arm.verbosity, robot.rates.for_arm(arm))  # type: ignore[attr-defined]
    }
    assert [t.name for t in heard] == [f"{encounter.decision_id}-00", f"{encounter.decision_id}-02"]


def test_a_voice_class_reports_speech_and_its_failures_degrade_the_turn(
    learner: Learner,
) -> None:
    """A Voice's Speech lands in the turn log; a voice that raises is a problem, not a crash."""

    class Printer:
        def __init__(self) -> None:
            self.calls = 0

        def speak(self, turn: RobotTurn) -> Speech:
            self.calls += 1
            if self.calls == 2:
                raise ConnectionError("speaker unplugged")
            return Speech(seconds=len(turn.text) / 15)

    printer = Printer()
    assert isinstance(printer, Voice)
    robot = Robot(learner, voice=printer)
    with robot.begin() as encounter:
        encounter.greet()
        encounter.hear("Where is the cafe?")
    robot_turns = [t for t in encounter.turns if t.speaker == "robot"]
    assert robot_turns[0].speech_seconds == pytest.approx(len(robot_turns[0].text) / 15)
    assert robot_turns[1].speech_seconds is None
    assert encounter.problems == ["voice: ConnectionError: speaker unplugged"]
    assert encounter.rewards["R_t"] == 0.0


def test_the_espeak_and_sota_paths_are_two_voices(learner: Learner, tmp_path: Path) -> None:
    """SynthesizerVoice writes real espeak-ng WAVs; SotaVoice adds the emulated robot's gestures."""
    with (
        EspeakTTS() as tts,
        SotaEmulator.on_pty() as emulator,
        SotaDriver.open(emulator.port) as driver,
    ):
        voice = SotaVoice(
            driver, SynthesizerVoice(tts, WavDirectory(tmp_path / "wav")), gesture_limit=np.int64(2)
        )
        robot = Robot(learner, voice=voice)
        with robot.begin() as encounter:
            encounter.greet()
            encounter.hear("Where are the toilets? Go left.")
        spoken = [t for t in encounter.turns if t.speaker == "robot"]
        assert all(t.audio is not None and t.audio.exists() and t.speech_seconds for t in spoken)
        assert all(len(t.gestures) <= 2 for t in spoken) and emulator.state.gestures
    with pytest.raises(InvalidArgumentError, match="either 'voice'"):
        Robot(learner, voice=print, synthesizer=EspeakTTS())


def test_counts_are_checked_like_every_other_count(learner: Learner) -> None:
    """gesture_limit takes numpy integers and refuses bools and fractions (speechbandit.checks)."""
    assert Robot(learner, gesture_limit=np.int64(2)).gesture_limit == 2
    for bad in (True, 1.5, 0, "2"):
        with pytest.raises(InvalidArgumentError, match="gesture_limit"):
            Robot(learner, gesture_limit=bad)  # type: ignore[arg-type]


def test_every_reward_stored_reaches_the_observers(learner: Learner) -> None:
    """observe_rewards sees transcript, tablet and direct rewards, duplicates marked as such."""
    seen: list[RecordedReward] = []
    robot = Robot(learner, responder=TemplateResponder())
    robot.observe_rewards(seen.append)
    robot.observe_rewards(lambda record: 1 / 0)  # a broken observer changes nothing
    with robot.begin() as encounter:
        encounter.greet()
        encounter.hear("Thanks, bye")
    robot.rate(encounter.decision_id, 7)
    assert robot.reward(encounter.decision_id, 1.0, signal="smiled", source="camera") is True
    assert robot.reward(encounter.decision_id, 1.0, signal="smiled") is False  # a duplicate
    assert [(r.signal, r.value, r.source, r.stored, r.learnt) for r in seen] == [
        ("R_c", 1.0, "transcript", True, False),
        ("R_t", 0.0, "transcript", True, False),
        ("rating", 7.0, "tablet", True, False),
        ("R_u", 1.0, "tablet", True, True),
        ("smiled", 1.0, "camera", True, False),
        ("smiled", 1.0, None, False, False),
    ]
    assert encounter.rewards["smiled"] == 1.0


class Sensors:
    """A context source: the camera at approach, then the first words."""

    def __init__(self) -> None:
        self.calls: list[str | None] = []

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        self.calls.append(utterance)
        if utterance is None:
            return {"crowd": "yes", "group": "single"}
        asks = "where" in utterance.lower() or "どこ" in utterance
        return {"ask_direction": "yes" if asks else "no", "group": "group"}


def test_a_context_source_is_asked_twice_and_the_style_is_chosen_at_the_first_utterance(
    learner: Learner,
) -> None:
    """Approach, then first words; the later answer wins per key; the ledger logs the merge."""
    sensors = Sensors()
    assert isinstance(sensors, ContextSource)
    heard: list[RobotTurn] = []
    robot = Robot(learner, voice=heard.append, context_source=sensors)
    encounter = robot.begin({"robot": "entrance"})
    assert sensors.calls == [None] and not encounter.decided
    with pytest.raises(UndecidedError):
        encounter.arm  # noqa: B018
    encounter.greet()  # before the style is chosen: concise, at the normal rate
    assert heard[0].arm is None and heard[0].speaking_rate == robot.rates["normal"]
    assert encounter.turns[0].text == robot.persona.greeting("concise")
    encounter.hear("Where is the bookshop?")
    assert sensors.calls == [None, "Where is the bookshop?"] and encounter.decided
    encounter.close()
    (row,) = interactions(learner.path)
    assert learner.decision(encounter.decision_id).context == {
        "robot": "entrance",
        "crowd": "yes",
        "group": "group",
        "ask_direction": "yes",
    }
    assert row["arm"] == encounter.arm.name
    silent = robot.begin()
    silent.greet()
    silent.close()  # never spoke: decided at closing with the approach context
    assert learner.decision(silent.decision_id).context == {"crowd": "yes", "group": "single"}


class Script:
    """Events with pauses: a float is a pause of that many seconds."""

    def __init__(self, events: list[Event | float]) -> None:
        self.events = events

    def listen(self, timeout: float | None) -> Event | None:
        if not self.events:
            return EndOfInput()
        event = self.events.pop(0)
        if isinstance(event, float):
            threading.Event().wait(event)
            return None
        return event

    def close(self) -> None:
        pass


def test_a_tablet_rating_keeps_the_encounter_open_and_silence_follows_the_phase(
    learner: Learner,
) -> None:
    """A rating mid-talk does not split the encounter; each phase has its own timeout."""
    robot = Robot(learner, responder=TemplateResponder())
    lines: list[str] = []
    silence = SilenceTimeouts(first=0.05, between=5.0, after=5.0)
    script = Script(
        [
            Arrival({"crowd": "no"}),
            Utterance("Where are the toilets?"),
            0.1,  # longer than `first`, shorter than `between`: still the same encounter
            Rating(6),  # on the tablet, mid-talk
            0.1,
            Utterance("And the exit?"),
            Arrival({}),
            0.1,  # this one never speaks: `first` ends it
            0.1,
        ]
    )
    assert robot.serve(script, silence_timeout=silence, poll=0.01, on_event=lines.append) == 2
    first, second = interactions(learner.path)
    assert first["R_u"] == 1.0 and first["R_t"] == 1.0
    assert [line for line in lines if line.startswith("= silence")] == [
        f"= silence (first): encounter {second['decision_id']} ends"
    ]
    with pytest.raises(InvalidArgumentError, match="first"):
        SilenceTimeouts(first=0)


def test_personas_speak_in_english_and_japanese(learner: Learner) -> None:
    """The neutral default names no robot; Sota's persona does; a Japanese persona greets in it."""
    robot = Robot(learner)
    assert "Sota" not in robot.persona.greeting("detailed")
    assert "Sakura" not in robot.responder.respond([], "hello", verbosity="detailed")
    # Another place's persona answers from the knowledge it is given (here the demo mall's).
    japanese = Persona(
        name="ロボ",
        place="駅前ビル",
        language="ja",
        knowledge={"en": DEMO_MALL, "ja": DEMO_MALL_JA},
    )
    assert japanese.greeting("detailed").startswith(
        "こんにちは、ようこそ！わたしは駅前ビルの案内ロボットのロボです"
    )
    assert SOTA_PERSONA.greeting("detailed").startswith("Hello, and welcome! I am Sota")
    robot = Robot(learner, persona=japanese, voice=lambda turn: None)
    with robot.begin() as encounter:
        assert (
            encounter.greet() == "こんにちは！何かお探しですか？"
            or "ようこそ" in encounter.turns[0].text
        )
        reply = encounter.hear("トイレはどこですか？")
    assert reply is not None and reply.startswith("トイレは1階")
    with pytest.raises(InvalidArgumentError):
        Persona(language="fr")
    with pytest.raises(InvalidArgumentError):
        Persona(greetings={"en": {"chatty": "Hi"}})


def test_graded_and_composite_rewards_in_the_loop(tmp_path: Path) -> None:
    """A graded rating learns the scaled 1-7 answer; a composite is stored when its inputs are."""
    from speechbandit.rewards import CompositeReward, GradedRating

    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=3), pulls_per_arm=1, seed=3)
    with Learner.open(tmp_path / "graded.db", policy, learn_from="mix") as learner:
        robot = Robot(
            learner,
            rating=GradedRating(),
            composites=[CompositeReward({"R_u_graded": 0.5, "R_t": 0.5}, signal="mix")],
        )
        with robot.begin() as encounter:
            encounter.greet()
            encounter.hear("Where is the cafe?")
            encounter.hear("And the toilets?")
        assert "mix" not in encounter.rewards  # waits for the rating
        assert robot.rate(encounter.decision_id, 5) == pytest.approx(4 / 6)
        stored = learner.decision(encounter.decision_id).rewards
        assert stored["mix"].value == pytest.approx(0.5 * 4 / 6 + 0.5 * 1.0)
        assert stored["mix"].source == "composite" and stored["rating"].value == 5.0
        assert learner.pending_ids() == []  # the composite was the learning signal
        with pytest.raises(InvalidArgumentError, match="binomial"):
            Robot(learner, rating=GradedRating(mode="binomial"))
        with pytest.raises(InvalidArgumentError, match="two sources"):
            Robot(learner, composites=[CompositeReward({"R_c": 1}, signal="R_t")])


def test_a_rating_given_as_a_reward_points_to_rate(learner: Learner) -> None:
    """robot.reward(id, 6) says to use rate() or signal='rating', and stores nothing."""
    robot = Robot(learner)
    with robot.begin() as encounter:
        encounter.greet()
    with pytest.raises(
        InvalidArgumentError, match=r"robot\.rate\(decision_id, 6\).*signal='rating'"
    ):
        robot.reward(encounter.decision_id, 6, signal="R_u")
    assert "R_u" not in learner.decision(encounter.decision_id).rewards


def test_the_consoles_operator_context_is_a_context_source(learner: Learner) -> None:
    """The console's OperatorContext plugs into the robot: what the operator set is decided on."""
    pytest.importorskip("starlette")
    from speechbandit.console.context import OperatorContext

    operator = OperatorContext()
    operator.set(crowd="yes")
    robot = Robot(learner, context_source=operator)
    with robot.begin() as encounter:
        encounter.greet()
        encounter.hear("Where is the station?")
    assert learner.decision(encounter.decision_id).context == {"crowd": "yes"}


def test_a_rating_stored_by_another_writer_also_keeps_the_encounter_open(
    learner: Learner,
) -> None:
    """A tablet server writing to the learner directly resets the silence clock once."""
    robot = Robot(learner, responder=TemplateResponder())
    lines: list[str] = []

    class Tablet(Script):
        def listen(self, timeout: float | None) -> Event | None:
            current = robot.current
            if len(self.events) == 3 and current is not None:  # mid-talk, on the tablet
                learner.reward(current.decision_id, 6, signal="rating", source="kiosk")
            return super().listen(timeout)

    script = Tablet([Utterance("Where are the toilets?"), 0.08, 0.08, 0.08])
    robot.serve(script, silence_timeout=0.05, poll=0.01, on_event=lines.append)
    (row,) = interactions(learner.path)
    assert row["rating"] == 6.0
    silences = [line for line in lines if line.startswith("= silence")]
    assert silences == [f"= silence (after): encounter {row['decision_id']} ends"]
