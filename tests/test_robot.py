"""The interaction loop: encounters, rewards, late rewards, degraded adapters, thread safety."""

from __future__ import annotations

import io
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import NO_REWARD, SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.adapters.espeak import EspeakTTS
from speechbandit.adapters.gpt import TemplateResponder
from speechbandit.adapters.sota import SotaDriver, SotaEmulator, gestures_for
from speechbandit.adapters.speech import Audio
from speechbandit.demo import CLOSING_LINES, FOLLOW_UP_LINES, VisitorPopulation
from speechbandit.errors import (
    ClosedError,
    InvalidArgumentError,
    InvalidStateError,
    UnavailableError,
)
from speechbandit.ledger import interactions, replay
from speechbandit.rewards import ConversationClosure, MajorityVote, MinTurns
from speechbandit.robot import (
    Arrival,
    Departure,
    EndOfInput,
    LineListener,
    Rating,
    Robot,
    Utterance,
    WavDirectory,
)
from speechbandit.robot.listener import Event


def make_learner(tmp_path: Path, learn_from: str = "R_u", seed: int = 1) -> Learner:
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=seed), pulls_per_arm=1, seed=seed)
    return Learner.open(tmp_path / "robot.db", policy, learn_from=learn_from)


@pytest.fixture
def learner(tmp_path: Path) -> Iterator[Learner]:
    with make_learner(tmp_path) as opened:
        yield opened


class FlakySynthesizer:
    """espeak-ng that is down for the calls whose index is in ``failing``."""

    def __init__(self, failing: set[int]) -> None:
        self.inner = EspeakTTS()
        self.failing = failing
        self.calls = 0
        self.rates: list[float] = []

    def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Audio:
        self.calls += 1
        self.rates.append(speaking_rate)
        if self.calls in self.failing:
            raise UnavailableError("TTS service down", component="synthesizer")
        return self.inner.synthesize(text, speaking_rate=speaking_rate)

    def close(self) -> None:
        self.inner.close()


class RecordingResponder(TemplateResponder):
    """The template responder, remembering the verbosity of every call."""

    def __init__(self) -> None:
        super().__init__()
        self.verbosities: list[str] = []

    def respond(self, history: Sequence[tuple[str, str]], user_text: str, *, verbosity: str) -> str:
        self.verbosities.append(verbosity)
        return super().respond(history, user_text, verbosity=verbosity)  # type: ignore[arg-type]


def test_an_encounter_applies_the_arm_to_every_turn_and_stores_its_rewards(
    learner: Learner, tmp_path: Path
) -> None:
    """The arm sets rate, verbosity and gestures of every turn; R_c and R_t are stored."""
    synthesizer = FlakySynthesizer(set())
    responder = RecordingResponder()
    with SotaEmulator.on_pty() as emulator, SotaDriver.open(emulator.port) as driver:
        robot = Robot(
            learner,
            responder=responder,
            synthesizer=synthesizer,
            audio=WavDirectory(tmp_path / "audio"),
            driver=driver,
        )
        with robot.begin({"crowd": "no"}) as encounter:
            encounter.greet()
            encounter.hear("Where are the toilets? They are on your left?")
            encounter.hear("Thank you, bye!")
        gestures = emulator.state.gestures
    arm = encounter.arm
    assert set(synthesizer.rates) == {robot.rates.for_arm(arm)}
    assert responder.verbosities == [arm.verbosity, arm.verbosity]  # type: ignore[attr-defined]
    assert [t.speaker for t in encounter.turns] == ["robot", "user", "robot", "user", "robot"]
    assert all(t.speech_seconds and t.audio and t.audio.exists() for t in encounter.turns[::2])
    expected = [tuple(gestures_for(t.text)) for t in encounter.turns[::2]]
    assert [t.gestures for t in encounter.turns[::2]] == expected
    assert gestures == [g for turn in expected for g in turn] and gestures
    assert encounter.rewards == {"R_c": 1.0, "R_t": 1.0}
    assert encounter.problems == []
    stored = learner.decision(encounter.decision_id).rewards
    assert {k: v.value for k, v in stored.items()} == {"R_c": 1.0, "R_t": 1.0}
    assert stored["R_c"].source == "transcript"


def test_rewards_follow_the_transcript_edge_cases(learner: Learner) -> None:
    """A silent visitor fails both; a farewell without thanks closes; one user turn fails R_t."""
    robot = Robot(learner, responder=TemplateResponder())
    silent = robot.begin()
    silent.greet()
    assert silent.close() == {"R_c": 0.0, "R_t": 0.0}
    farewell = robot.begin()
    farewell.greet()
    farewell.hear("Bye!")
    assert farewell.close() == {"R_c": 1.0, "R_t": 0.0}
    twice = robot.begin()
    twice.greet()
    twice.say("Are you looking for something?")  # the robot twice in a row: one turn
    twice.hear("Where is the cafe?")
    assert twice.close() == {"R_c": 0.0, "R_t": 0.0}


def test_encounters_are_one_at_a_time_and_closed_ones_refuse_turns(learner: Learner) -> None:
    """begin() while one is open raises; a closed encounter refuses turns; closing is idempotent."""
    robot = Robot(learner, responder=TemplateResponder())
    encounter = robot.begin()
    with pytest.raises(InvalidStateError):
        robot.begin()
    with pytest.raises(InvalidArgumentError):
        encounter.hear("   ")
    encounter.greet()
    encounter.close()
    with pytest.raises(ClosedError):
        encounter.hear("hello")
    assert isinstance(ClosedError("x", component="encounter"), ClosedError)
    assert not isinstance(ClosedError("x", component="encounter"), ValueError)
    before = learner.decision(encounter.decision_id).rewards
    assert encounter.close() == {"R_c": 0.0, "R_t": 0.0} == encounter.rewards
    assert learner.decision(encounter.decision_id).rewards == before
    robot.close()
    robot.close()  # idempotent
    with pytest.raises(ClosedError, match="this robot is closed"):
        robot.begin()


def test_late_rating_arrives_while_the_next_visitor_is_served(learner: Learner) -> None:
    """A rating for the previous encounter is stored during the next; bad ratings are refused."""
    robot = Robot(learner, responder=TemplateResponder())
    first = robot.begin()
    first.greet()
    first.close()
    assert robot.status().last is not None
    assert robot.status().last.awaiting == ("R_u",)  # type: ignore[union-attr]
    second = robot.begin()
    assert robot.rate(first.decision_id, 7) == 1.0
    for bad in (0, 8, float("nan"), "six", 5.5):
        with pytest.raises(InvalidArgumentError):
            robot.rate(first.decision_id, bad)
    second.greet()
    second.close()
    assert robot.rate(second.decision_id, 3) == 0.0
    rewards = learner.decision(first.decision_id).rewards
    assert rewards["R_u"].value == 1.0 and rewards["rating"].value == 7.0
    assert rewards["R_u"].source == "tablet"
    assert learner.pending_ids() == []


def test_observer_votes_decide_by_majority_and_time_out_as_no_reward(tmp_path: Path) -> None:
    """2 of 3 votes decide at once; a double vote counts once; a tie times out as no reward."""
    with make_learner(tmp_path, learn_from="R_c") as learner:
        robot = Robot(
            learner,
            responder=TemplateResponder(),
            closure=None,
            observers=[MajorityVote(3, signal="R_c", observers=("A", "B", "C"))],
            vote_timeout=0.05,
        )
        decided = robot.begin()
        decided.close()
        first = robot.vote(decided.decision_id, "A", True)
        assert (first.counted, first.decided, first.reward) == (True, False, None)
        again = robot.vote(decided.decision_id, "A", True)  # counts once
        assert (again.counted, again.votes, again.decided) == (False, 1, False)
        assert robot.vote(decided.decision_id, "B", True).reward == 1.0
        with pytest.raises(InvalidArgumentError):
            robot.vote(decided.decision_id, "C", False)  # the ballot is decided
        with pytest.raises(InvalidArgumentError):
            robot.vote("no-such-decision", "A", True)
        tied = robot.begin()
        tied.close()
        robot.vote(tied.decision_id, "A", True)
        robot.vote(tied.decision_id, "B", False)
        threading.Event().wait(0.1)
        swept = robot.sweep()
        assert [(o.decision_id, o.signal, o.reward) for o in swept] == [
            (tied.decision_id, "R_c", NO_REWARD)
        ]
        assert learner.decision(decided.decision_id).rewards["R_c"].value == 1.0
        assert "R_c" not in learner.decision(tied.decision_id).rewards
        assert robot.agreement() == {"R_c": {"A": 1.0, "B": 1.0}}
        assert learner.pending_ids() == [tied.decision_id]


def test_signal_sources_are_checked(learner: Learner) -> None:
    """The same signal from two sources, or a bad timeout, is refused."""
    with pytest.raises(InvalidArgumentError, match="two sources"):
        Robot(learner, responder=TemplateResponder(), observers=[MajorityVote(signal="R_c")])
    with pytest.raises(InvalidArgumentError, match="two sources"):
        Robot(learner, responder=TemplateResponder(), min_turns=MinTurns(signal="R_c"))
    with pytest.raises(InvalidArgumentError, match="vote_timeout"):
        Robot(learner, responder=TemplateResponder(), vote_timeout=0)


def test_the_loop_survives_failing_adapters_and_keeps_the_ledger_intact(tmp_path: Path) -> None:
    """Robot unplugged and re-plugged, TTS down: encounters degrade, all stored, replay agrees."""
    population = VisitorPopulation(seed=5)
    synthesizer = FlakySynthesizer({3, 4, 9})
    link = tmp_path / "sota"
    with (
        SotaEmulator.on_pty(link=link) as emulator,
        SotaDriver.open(str(link), reconnect_delay=0.01, max_reconnect_delay=0.02) as driver,
        make_learner(tmp_path) as learner,
    ):
        robot = Robot(
            learner, responder=TemplateResponder(), synthesizer=synthesizer, driver=driver
        )
        encounters = []
        for index in range(12):
            if index == 4:
                emulator.hangup()  # the USB cable is pulled mid-run
            if index == 8:
                emulator.reopen()
                threading.Event().wait(0.05)
            visitor = population.arrive()
            with robot.begin(visitor.context) as encounter:
                reaction = visitor.react(encounter.arm)
                encounter.greet()
                for line in reaction.lines:
                    encounter.hear(line)
            robot.rate(encounter.decision_id, reaction.rating)
            encounters.append(encounter)
        assert driver.connected
    robot_problems = [e for e in encounters[4:8] if any(p.startswith("robot") for p in e.problems)]
    assert len(robot_problems) == 4
    assert not any(p.startswith("robot") for e in encounters[9:] for p in e.problems)
    tts_problems = [p for e in encounters for p in e.problems if p.startswith("synthesizer")]
    assert len(tts_problems) == 3 and "TTS service down" in tts_problems[0]
    assert robot.status().problems >= 7
    rows = interactions(tmp_path / "robot.db")
    assert [row["decision_id"] for row in rows] == [e.decision_id for e in encounters]
    assert all(row[s] is not None for row in rows for s in ("R_u", "R_c", "R_t", "rating"))
    with Learner.open(tmp_path / "robot.db") as reopened:
        replayed = replay(tmp_path / "robot.db")
        assert reopened.posteriors() == {a.name: replayed.posterior(a) for a in SPEECH_ARMS}  # type: ignore[attr-defined]


def test_a_responder_failure_falls_back_and_is_logged(learner: Learner) -> None:
    """A responder that raises makes the robot say its fallback line; the encounter notes it."""

    class Down:
        def respond(self, history: object, user_text: str, *, verbosity: str) -> str:
            raise ConnectionError("model unreachable")

        def close(self) -> None:
            pass

    robot = Robot(learner, responder=Down())
    with robot.begin() as encounter:
        encounter.greet()
        assert encounter.hear("Where is the cafe?") == robot.fallback
    assert encounter.problems == ["responder: ConnectionError: model unreachable"]
    assert encounter.rewards["R_t"] == 0.0


def test_rewards_from_another_thread_are_stored_at_once(learner: Learner) -> None:
    """A console thread rates the last encounter while the loop serves the next; all are stored.

    No queue and no shared lock: the learner is thread-safe, so a rating from
    another thread is in the ledger when ``rate`` returns.
    """
    robot = Robot(learner, responder=TemplateResponder())
    rated: list[str] = []
    done = threading.Event()

    refused: list[Exception] = []

    def console() -> None:
        try:
            robot.rate("no-such-decision", 6)
        except InvalidArgumentError as exc:
            refused.append(exc)
        while not done.is_set():
            last = robot.status().last
            if last is not None and last.decision_id not in rated:
                robot.rate(last.decision_id, 6)
                assert learner.decision(last.decision_id).rewards["R_u"].value == 1.0
                rated.append(last.decision_id)
                learner.decision_ids()

    thread = threading.Thread(target=console)
    thread.start()
    ids = []
    try:
        for _ in range(20):
            with robot.begin() as encounter:
                encounter.greet()
                encounter.hear("Where are the toilets?")
            ids.append(encounter.decision_id)
            while encounter.decision_id not in rated:
                threading.Event().wait(0.001)
    finally:
        done.set()
        thread.join()
    assert len(refused) == 1 and "no-such-decision" in str(refused[0])
    assert rated == ids
    assert all(learner.decision(i).rewards["R_u"].value == 1.0 for i in ids)
    assert sum(b.alpha + b.beta - 2 for b in learner.posteriors().values()) == 20


class Script:
    """A listener that plays a list of events, one per call."""

    def __init__(self, events: list[Event | None]) -> None:
        self.events = events

    def listen(self, timeout: float | None) -> Event | None:
        if not self.events:
            return EndOfInput()
        event = self.events.pop(0)
        if event is None and timeout:
            threading.Event().wait(timeout)
        return event

    def close(self) -> None:
        pass


def test_serve_turns_listener_events_into_encounters(learner: Learner) -> None:
    """Arrivals, utterances, departures, ratings and silence drive encounters and the ledger."""
    robot = Robot(learner, responder=TemplateResponder())
    lines: list[str] = []
    script = Script(
        [
            Arrival({"crowd": "yes", "group": "single"}),
            Utterance("Where are the toilets?"),
            Utterance("Thanks!"),
            Departure(),
            Rating(6),
            Utterance("Hello"),  # a visitor who starts talking: a new encounter
            None,
            None,  # silence ends it
            Utterance("Is there a bookshop?"),  # a third, closed by the end of input
        ]
    )
    served = robot.serve(script, silence_timeout=0.02, poll=0.01, on_event=lines.append)
    assert served == 3
    rows = interactions(learner.path)
    assert [row["crowd"] for row in rows] == ["yes", None, None]
    assert [row["R_c"] for row in rows] == [1.0, 0.0, 0.0]
    assert [row["R_u"] for row in rows] == [1.0, None, None]
    assert any(line.startswith("= silence (between)") for line in lines)
    assert robot.current is None


def test_serve_closes_the_open_encounter_on_ctrl_c(learner: Learner) -> None:
    """A KeyboardInterrupt from the listener still stores the open encounter's rewards."""

    class Interrupted(Script):
        def listen(self, timeout: float | None) -> Event | None:
            if not self.events:
                raise KeyboardInterrupt
            return super().listen(timeout)

    robot = Robot(learner, responder=TemplateResponder())
    with pytest.raises(KeyboardInterrupt):
        robot.serve(Interrupted([Utterance("Where is the cafe?"), Utterance("bye")]))
    (row,) = interactions(learner.path)
    assert row["R_c"] == 1.0 and row["R_t"] == 1.0


def test_line_listener_parses_commands_and_times_out_on_a_pipe() -> None:
    """Lines become events; a pipe with nothing to read times out; bad commands raise."""
    listener = LineListener(io.BytesIO(b"/visitor crowd=yes n=2 ok=true\n/rate 6\n/bye\n/quit\n"))
    assert listener.listen(0.1) == Arrival({"crowd": "yes", "n": 2, "ok": True})
    assert listener.listen(0.1) == Rating(6)
    assert listener.listen(0.1) == Departure()
    assert listener.listen(0.1) == EndOfInput()
    read, write = __import__("os").pipe()
    with open(read, "rb", buffering=0) as reader, open(write, "wb", buffering=0) as writer:
        piped = LineListener(reader)  # type: ignore[arg-type]
        assert piped.listen(0.01) is None
        writer.write(b"Hello\n/dance\n")
        assert piped.listen(0.5) == Utterance("Hello")
        with pytest.raises(InvalidArgumentError, match="unknown command"):
            piped.listen(0.5)
        writer.close()
        assert piped.listen(0.5) == EndOfInput()


def test_scripted_lines_carry_the_closure_they_are_meant_to() -> None:
    """Every closing line closes the talk, and no follow-up line does (the demo's labels hold)."""
    closure = ConversationClosure()
    assert all(closure.closes(line) for line in CLOSING_LINES)
    assert not any(closure.closes(line) for line in FOLLOW_UP_LINES)


def test_simulated_visitors_follow_the_paper_rates() -> None:
    """Over many visitors, FC's R_u and SC's R_t rates are near the paper's uniform-table rates."""
    from speechbandit.paper import paper_counts

    population = VisitorPopulation(seed=11)
    arm = {a.name: a for a in SPEECH_ARMS}
    n = 3000
    fc = [population.arrive().react(arm["FC"]) for _ in range(n)]
    sc = [population.arrive().react(arm["SC"]) for _ in range(n)]
    closure, turns = ConversationClosure(), MinTurns(2)
    u_fc = sum(r.rating >= 6 for r in fc) / n
    t_sc = (
        sum(
            turns.reward(
                [
                    ("robot", "Hi"),
                    *[p for line in r.lines for p in (("user", line), ("robot", "ok"))],
                ]
            )
            for r in sc
        )
        / n
    )
    c_fc = (
        sum(closure.reward([("user", line) for line in r.lines] or [("robot", "Hi")]) for r in fc)
        / n
    )
    expected_u = paper_counts("R_u")["FC"][1] / paper_counts("R_u")["FC"][0]
    expected_t = paper_counts("R_t")["SC"][1] / paper_counts("R_t")["SC"][0]
    expected_c = paper_counts("R_c")["FC"][1] / paper_counts("R_c")["FC"][0]
    assert abs(u_fc - expected_u) < 0.05
    assert abs(t_sc - expected_t) < 0.05
    assert abs(c_fc - expected_c) < 0.05


LINES = st.sampled_from(
    ["Where are the toilets?", "Thank you!", "bye", "How do I get there?", "Hello", "ありがとう"]
)
ACTIONS = st.lists(
    st.one_of(st.tuples(st.just("say"), LINES), st.tuples(st.just("hear"), LINES)), max_size=6
)


@settings(max_examples=25, deadline=None)
@given(actions=ACTIONS, greet=st.booleans())
def test_stored_rewards_are_the_reward_sources_on_the_turn_log(
    actions: list[tuple[str, str]], greet: bool
) -> None:
    """For any sequence of turns, the ledger holds R_c and R_t as computed on the turn log."""
    with tempfile.TemporaryDirectory() as tmp, make_learner(Path(tmp)) as learner:
        robot = Robot(learner, responder=TemplateResponder())
        with robot.begin() as encounter:
            if greet:
                encounter.greet()
            for kind, line in actions:
                if kind == "say":
                    encounter.say(line)
                else:
                    encounter.hear(line, reply=False)
        turns = encounter.transcript
        expected = {}
        for source in (ConversationClosure(), MinTurns(2)):
            value = source.reward(turns)
            if value is not NO_REWARD:
                expected[source.signal] = value
        stored = learner.decision(encounter.decision_id).rewards
        assert {k: v.value for k, v in stored.items()} == expected == encounter.rewards
        assert len(turns) == len(actions) + int(greet)
