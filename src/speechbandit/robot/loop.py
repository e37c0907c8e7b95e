"""The robot's interaction loop: one :class:`Encounter` per visitor, rewards joined later.

A :class:`Robot` wires a :class:`~speechbandit.Learner` (the policy behind
its ledger), a speech synthesizer, a responder, an optional Sota driver and
the study's reward sources. Per visitor:

1. :meth:`Robot.begin` decides (the learner picks an arm, with whatever
   context is known) and returns the open :class:`Encounter`;
2. :meth:`Encounter.greet` speaks the proximity greeting (R1), and
   :meth:`Encounter.hear` answers each user turn: the arm's verbosity goes
   to the responder, its rate to the synthesizer, the words to the robot's
   gestures; every turn is logged;
3. :meth:`Encounter.close` ends it and stores the rewards computable at
   once (R_c from the transcript, R_t from the turn log);
4. late rewards (the tablet's rating, observers' votes) arrive whenever
   they come, through :meth:`Robot.rate`, :meth:`Robot.vote` and
   :meth:`Robot.reward`, from any thread, while the next visitor is served.

An adapter that fails (the robot unplugged, the TTS down, the model
unreachable) degrades the encounter: the failure is logged (``logging`` and
:attr:`Encounter.problems`) and the encounter goes on without it. The
ledger is never left inconsistent: every call on the learner goes through
one lock (pass your own ``lock`` to share the learner with another thread,
such as a web console).

Examples
--------
>>> import tempfile, pathlib
>>> from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
>>> from speechbandit.adapters.gpt import TemplateResponder
>>> from speechbandit.robot import Robot
>>> path = pathlib.Path(tempfile.mkdtemp()) / "mall.db"
>>> policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=3), pulls_per_arm=5, seed=3)
>>> learner = Learner.open(path, policy, learn_from="R_u")
>>> robot = Robot(learner, responder=TemplateResponder())
>>> with robot.begin({"crowd": "no"}) as encounter:
...     _ = encounter.greet()
...     _ = encounter.hear("Where are the toilets?")
...     _ = encounter.hear("Thank you, bye!")
>>> encounter.arm.name, encounter.rewards
('FC', {'R_c': 1.0, 'R_t': 1.0})
>>> robot.rate(encounter.decision_id, 6)  # the tablet's rating, later
1.0
>>> sorted(learner.decision(encounter.decision_id).rewards)
['R_c', 'R_t', 'R_u', 'rating']
>>> robot.close(); learner.close()
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from contextlib import AbstractContextManager
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Final, Literal

import attrs

from ..adapters.speech import SpeakingRates
from ..arms import Arm
from ..errors import InvalidArgumentError
from ..ledger import Decision, Learner, UnknownDecisionError
from ..protocols import NO_REWARD, NoReward
from ..rewards import Ballot, ConversationClosure, MajorityVote, MinTurns, Turn, UserRating
from .audio import AudioSink
from .listener import Arrival, Departure, EndOfInput, Listener, Rating, Utterance, Vote

if TYPE_CHECKING:
    from ..adapters.gpt import Responder
    from ..adapters.sota import SotaDriver
    from ..adapters.speech import Synthesizer

__all__ = [
    "DEFAULT_FALLBACK",
    "DEFAULT_GREETINGS",
    "Encounter",
    "EncounterClosedError",
    "EncounterStatus",
    "Robot",
    "RobotBusyError",
    "RobotStatus",
    "TurnRecord",
]

logger = logging.getLogger("speechbandit.robot")

#: The proximity greeting (R1), per verbosity.
DEFAULT_GREETINGS: Final[Mapping[str, str]] = {
    "concise": "Hello! Can I help you?",
    "detailed": (
        "Hello, and welcome! I am Sota, the guide robot of this mall. I can tell you where "
        "the shops, restaurants, toilets and exits are. What are you looking for today?"
    ),
}
#: What the robot says when its responder fails.
DEFAULT_FALLBACK: Final = "Sorry, I cannot answer that right now."

State = Literal["open", "closed"]
#: A responder's history entry: who spoke (the visitor or the robot) and what.
HistoryTurn = tuple[Literal["user", "assistant"], str]


class EncounterClosedError(InvalidArgumentError):
    """An encounter was used after it was closed."""


class RobotBusyError(InvalidArgumentError):
    """:meth:`Robot.begin` was called while another encounter is still open."""


@attrs.frozen
class TurnRecord:
    """One turn of the log: who spoke, what, when, and what the robot did with it."""

    speaker: Literal["robot", "user"]
    text: str
    #: Seconds since the encounter began.
    at: float
    #: Length of the synthesized speech (None: not synthesized).
    speech_seconds: float | None = None
    #: The WAV file written, if any.
    audio: Path | None = None
    #: Gestures the robot accepted for this turn.
    gestures: tuple[str, ...] = ()


@attrs.frozen
class EncounterStatus:
    """A snapshot of an encounter, safe to read from any thread."""

    decision_id: str
    arm: str
    context: Mapping[str, Any]
    state: State
    #: Wall-clock times (seconds since the epoch).
    started: float
    ended: float | None
    turns: int
    #: Reward signals stored so far, and their values.
    rewards: Mapping[str, float]
    #: Signals still expected later (the rating, observers' votes).
    awaiting: tuple[str, ...]
    problems: tuple[str, ...]


@attrs.frozen
class RobotStatus:
    """What the robot is doing: the open encounter, the last one closed, and counts."""

    current: EncounterStatus | None
    last: EncounterStatus | None
    encounters: int
    problems: int


def _check_text(text: object, what: str) -> str:
    if not isinstance(text, str) or not text.strip():
        raise InvalidArgumentError(f"{what} must be a non-empty string, got {text!r}")
    return text.strip()


class Encounter:
    """One visitor's interaction: its decision, turn log, transcript, problems and rewards.

    Made by :meth:`Robot.begin`; a context manager that closes on exit.
    """

    def __init__(self, robot: Robot, decision: Decision, *, speak: bool) -> None:
        self._robot = robot
        self.decision: Decision = decision
        self.speak = speak
        self._start = time.monotonic()
        self.started: float = time.time()
        self.ended: float | None = None
        self.turns: list[TurnRecord] = []
        #: Adapter failures, as "<adapter>: <error>" lines.
        self.problems: list[str] = []
        #: Reward signals stored for this encounter, and their values.
        self.rewards: dict[str, float] = {}
        self._state: State = "open"
        self._robot_failed = False

    def __repr__(self) -> str:
        return (
            f"Encounter({self.decision_id}, arm={self.arm.name}, {self._state}, "
            f"{len(self.turns)} turns)"
        )

    def __enter__(self) -> Encounter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._state == "open":
            self.close()

    @property
    def decision_id(self) -> str:
        """The ledger's id of this encounter's decision."""
        return self.decision.id

    @property
    def arm(self) -> Arm:
        """The speech style chosen for every turn of this encounter."""
        return self.decision.arm

    @property
    def state(self) -> State:
        """``"open"`` until :meth:`close`."""
        return self._state

    @property
    def transcript(self) -> list[Turn]:
        """The turns as :class:`~speechbandit.rewards.Turn` values, for the reward sources."""
        return [Turn(t.speaker, t.text) for t in self.turns]

    @property
    def history(self) -> list[HistoryTurn]:
        """The turns as a responder's ``(role, text)`` history."""
        return [("user" if t.speaker == "user" else "assistant", t.text) for t in self.turns]

    def _check_open(self) -> None:
        if self._state != "open":
            raise EncounterClosedError(f"encounter {self.decision_id} is closed")

    def greet(self, text: str | None = None) -> str:
        """Speak the proximity greeting (R1) in the arm's style; returns what was said."""
        self._check_open()
        if text is None:
            verbosity = getattr(self.arm, "verbosity", None)
            greetings = self._robot.greetings
            text = greetings.get(verbosity, next(iter(greetings.values())))  # type: ignore[arg-type]
        return self.say(text)

    def say(self, text: str) -> str:
        """Speak ``text`` as a robot turn: synthesized at the arm's rate, with gestures."""
        self._check_open()
        text = _check_text(text, "the robot's text")
        at = time.monotonic() - self._start
        seconds, audio, gestures = self._robot._perform(self, text, len(self.turns))
        self._append(TurnRecord("robot", text, at, seconds, audio, gestures))
        return text

    def hear(self, text: str, *, reply: bool = True) -> str | None:
        """Log the visitor's turn and, unless ``reply=False``, answer it; returns the reply."""
        self._check_open()
        text = _check_text(text, "the visitor's text")
        history = self.history
        self._append(TurnRecord("user", text, time.monotonic() - self._start))
        if not reply:
            return None
        answer = self._robot._answer(self, history, text)
        return self.say(answer)

    def _append(self, record: TurnRecord) -> None:
        with self._robot._state_lock:
            self.turns.append(record)

    def problem(self, adapter: str, error: BaseException | str) -> None:
        """Record that ``adapter`` failed; the encounter goes on without it."""
        message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
        line = f"{adapter}: {message}"
        logger.warning("encounter %s degraded: %s", self.decision_id, line)
        with self._robot._state_lock:
            self.problems.append(line)
            self._robot._problems += 1

    def close(self) -> dict[str, float]:
        """End the encounter and store the rewards computable now; returns them."""
        self._check_open()
        return self._robot._close(self)

    def to_dict(self) -> dict[str, Any]:
        """The encounter as JSON-ready data: decision, arm, context, turns, problems, rewards."""
        with self._robot._state_lock:
            return {
                "decision_id": self.decision_id,
                "arm": self.arm.name,
                "context": dict(self.decision.context),
                "started": self.started,
                "ended": self.ended,
                "turns": [
                    {
                        "speaker": t.speaker,
                        "text": t.text,
                        "at": round(t.at, 4),
                        "speech_seconds": t.speech_seconds,
                        "audio": None if t.audio is None else str(t.audio),
                        "gestures": list(t.gestures),
                    }
                    for t in self.turns
                ],
                "problems": list(self.problems),
                "rewards": dict(self.rewards),
            }

    def status(self) -> EncounterStatus:
        """A snapshot of this encounter (thread-safe)."""
        with self._robot._state_lock:
            return self._status()

    def _status(self) -> EncounterStatus:
        return EncounterStatus(
            decision_id=self.decision_id,
            arm=self.arm.name,
            context=dict(self.decision.context),
            state=self._state,
            started=self.started,
            ended=self.ended,
            turns=len(self.turns),
            rewards=dict(self.rewards),
            awaiting=tuple(self._robot._awaiting(self)),
            problems=tuple(self.problems),
        )


class Robot:
    """A robot that learns how to speak: the learner, its adapters and the reward sources.

    Parameters
    ----------
    learner : Learner
        The policy behind its ledger; the robot does not close it.
    responder : Responder
        Answers each user turn at the arm's verbosity
        (:class:`~speechbandit.adapters.gpt.TemplateResponder`, ``OpenAIResponder``).
    synthesizer : Synthesizer, optional
        Speaks each robot turn at the arm's rate (``EspeakTTS``, ``GoogleTTS``);
        None: text only.
    audio : AudioSink, optional
        Where the speech goes (:class:`~speechbandit.robot.WavDirectory`,
        :class:`~speechbandit.robot.CommandPlayer`); None: synthesized and dropped.
    driver : SotaDriver, optional
        Gestures from the words, face and eyes; None: no robot body.
    rates : SpeakingRates
        Rate level to TTS multiplier (the study's 0.80/1.20/1.60 by default).
    closure, min_turns : optional
        R_c from the transcript and R_t from the turn log, stored when an
        encounter closes; None leaves the signal to other sources.
    rating : UserRating, optional
        R_u (and the raw ``rating`` signal) from :meth:`rate`; None: no tablet.
    observers : sequence of MajorityVote
        Observers' votes per signal (:meth:`vote`); each signal once, and not
        also computed from the transcript.
    vote_timeout : float, optional
        Seconds after an encounter closes after which an undecided ballot is
        closed by its tie rule (see :meth:`sweep`); None: wait for every voter.
    greetings : mapping of verbosity to text
        The proximity greeting (R1).
    fallback : str
        What the robot says when the responder fails.
    lock : lock, optional
        Serialises every call the robot makes on the learner; share it with
        any other thread that uses the same learner.
    gesture_limit : int
        The most gestures per robot turn.
    transcripts : path, optional
        A JSON Lines file to which every closed encounter is appended: its
        decision id, arm, context, turn log, problems and the rewards stored
        at closing (:meth:`Encounter.to_dict`).

    Notes
    -----
    Threads: make the robot, and run its loop (:meth:`begin`, the
    encounter's methods, :meth:`serve`), in the thread that opened the
    learner, because a SQLite store may only be used from that thread.
    :meth:`rate`, :meth:`vote`, :meth:`reward` and :meth:`status` may be
    called from any thread: rewards from other threads are checked at once
    and stored by the loop's thread at its next step (:meth:`drain`, which
    :meth:`begin`, :meth:`Encounter.close` and :meth:`serve` call).
    """

    def __init__(
        self,
        learner: Learner,
        *,
        responder: Responder,
        synthesizer: Synthesizer | None = None,
        audio: AudioSink | None = None,
        driver: SotaDriver | None = None,
        rates: SpeakingRates | None = None,
        closure: ConversationClosure | None = ConversationClosure(),  # noqa: B008
        min_turns: MinTurns | None = MinTurns(2),  # noqa: B008
        rating: UserRating | None = UserRating(),  # noqa: B008
        observers: Sequence[MajorityVote] = (),
        vote_timeout: float | None = None,
        greetings: Mapping[str, str] = DEFAULT_GREETINGS,
        fallback: str = DEFAULT_FALLBACK,
        lock: AbstractContextManager[Any] | None = None,
        gesture_limit: int = 3,
        transcripts: str | os.PathLike[str] | None = None,
    ) -> None:
        if not isinstance(learner, Learner):
            raise InvalidArgumentError(f"learner must be a Learner, got {learner!r}")
        if not callable(getattr(responder, "respond", None)):
            raise InvalidArgumentError(f"responder must have respond(), got {responder!r}")
        if synthesizer is not None and not callable(getattr(synthesizer, "synthesize", None)):
            raise InvalidArgumentError(f"synthesizer must have synthesize(), got {synthesizer!r}")
        if audio is not None and not callable(getattr(audio, "play", None)):
            raise InvalidArgumentError(f"audio must have play(), got {audio!r}")
        if closure is not None and not isinstance(closure, ConversationClosure):
            raise InvalidArgumentError(f"closure must be a ConversationClosure, got {closure!r}")
        if min_turns is not None and not isinstance(min_turns, MinTurns):
            raise InvalidArgumentError(f"min_turns must be a MinTurns, got {min_turns!r}")
        if rating is not None and not isinstance(rating, UserRating):
            raise InvalidArgumentError(f"rating must be a UserRating, got {rating!r}")
        immediate = [s for s in (closure, min_turns) if s is not None]
        signals = [s.signal for s in immediate]
        if rating is not None:
            signals += [rating.signal, rating.raw_signal]
        self.observers: dict[str, MajorityVote] = {}
        for vote in observers:
            if not isinstance(vote, MajorityVote):
                raise InvalidArgumentError(f"observers must be MajorityVote values, got {vote!r}")
            signals.append(vote.signal)
            self.observers[vote.signal] = vote
        duplicated = sorted({s for s in signals if signals.count(s) > 1})
        if duplicated:
            raise InvalidArgumentError(
                f"reward signal(s) {', '.join(duplicated)} would come from two sources; "
                "give each signal one source"
            )
        if vote_timeout is not None and (
            isinstance(vote_timeout, bool)
            or not isinstance(vote_timeout, (int, float))
            or not vote_timeout > 0
        ):
            raise InvalidArgumentError(
                f"vote_timeout must be positive seconds, got {vote_timeout!r}"
            )
        if not isinstance(greetings, Mapping) or not greetings:
            raise InvalidArgumentError("greetings must map verbosity levels to texts")
        for level, text in greetings.items():
            _check_text(text, f"greetings[{level!r}]")
        if (
            isinstance(gesture_limit, bool)
            or not isinstance(gesture_limit, int)
            or gesture_limit < 1
        ):
            raise InvalidArgumentError(f"gesture_limit must be an int >= 1, got {gesture_limit!r}")
        self.learner = learner
        self.responder = responder
        self.synthesizer = synthesizer
        self.audio = audio
        self.driver = driver
        self.rates = SpeakingRates() if rates is None else rates
        self.closure = closure
        self.min_turns = min_turns
        self.rating = rating
        self.vote_timeout = None if vote_timeout is None else float(vote_timeout)
        self.greetings = dict(greetings)
        self.fallback = _check_text(fallback, "fallback")
        self.gesture_limit = gesture_limit
        self.transcripts = None if transcripts is None else Path(transcripts)
        self.lock: AbstractContextManager[Any] = threading.Lock() if lock is None else lock
        # The learner's store may only be used from the thread that opened it (SQLite), so
        # rewards from other threads are queued for this one.
        self._owner = threading.get_ident()
        self._queue: queue.SimpleQueue[tuple[str, tuple[tuple[str, float], ...], str | None]] = (
            queue.SimpleQueue()
        )
        self._state_lock = threading.Lock()
        with self.lock:
            self._known = set(learner.decision_ids())
        self._current: Encounter | None = None
        self._last: Encounter | None = None
        self._encounters = 0
        self._problems = 0
        # decision id -> signal -> (ballot, closed-at monotonic time or None while open)
        self._ballots: dict[str, dict[str, list[Any]]] = {}
        self._open_ratings: set[str] = set()
        self._closed = False

    def __repr__(self) -> str:
        return f"Robot({self.learner.path.name}, {self._encounters} encounters)"

    def __enter__(self) -> Robot:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- the encounter ----------------------------------------------------------

    def begin(
        self,
        context: Mapping[str, Any] | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
        speak: bool = True,
    ) -> Encounter:
        """A visitor came near: decide the arm (durably) and open the encounter.

        Parameters
        ----------
        context : mapping, optional
            What is known now (crowd, group, asked for directions...), JSON-ready.
        allowed : iterable of arms, optional
            Restrict this choice.
        speak : bool
            False skips synthesis for this encounter (text and gestures only).

        Raises
        ------
        RobotBusyError
            An encounter is still open (close it first).
        """
        if self._closed:
            raise EncounterClosedError("this robot is closed")
        if self._current is not None:
            raise RobotBusyError(
                f"encounter {self._current.decision_id} is still open; close it first"
            )
        self.drain()
        with self.lock:
            decision = self.learner.decide(context, allowed=allowed)
        encounter = Encounter(self, decision, speak=bool(speak))
        with self._state_lock:
            self._known.add(decision.id)
            self._current = encounter
            self._encounters += 1
            if self.rating is not None:
                self._open_ratings.add(decision.id)
            if self.observers:
                self._ballots[decision.id] = {
                    signal: [vote.ballot(), None] for signal, vote in self.observers.items()
                }
        logger.info("encounter %s: arm %s, context %s", decision.id, decision.arm.name, context)
        self._device("eyes", lambda d: d.leds((0, 160, 255)), encounter)
        return encounter

    def _device(self, what: str, action: Callable[[SotaDriver], Any], encounter: Encounter) -> Any:
        if self.driver is None or encounter._robot_failed:
            return None
        try:
            return action(self.driver)
        except Exception as exc:  # the robot unplugged, busy, or buggy: go on without it
            encounter.problem(f"robot {what}", exc)
            # Once per encounter: the driver's backoff decides when to try the robot again.
            encounter._robot_failed = True
        return None

    def _perform(
        self, encounter: Encounter, text: str, index: int
    ) -> tuple[float | None, Path | None, tuple[str, ...]]:
        """Say ``text`` in the encounter's style: synthesize, queue the gestures, speak."""
        seconds: float | None = None
        path: Path | None = None
        speech = None
        if self.synthesizer is not None and encounter.speak:
            try:
                speech = self.synthesizer.synthesize(
                    text, speaking_rate=self.rates.for_arm(encounter.arm)
                )
            except Exception as exc:
                encounter.problem("synthesizer", exc)
        # A pose interrupts the robot's motion queue: each turn starts its own gestures, which
        # the robot plays while the speech (below, blocking for a player) is heard.
        self._device("pose", lambda d: d.pose(duration_ms=300, HEAD_Y=0, HEAD_P=-5), encounter)
        played = self._device(
            "gestures", lambda d: d.say_gestures(text, limit=self.gesture_limit), encounter
        )
        if speech is not None:
            seconds = float(speech.duration)
            if self.audio is not None:
                try:
                    path = self.audio.play(speech, name=f"{encounter.decision_id}-{index:02d}")
                except Exception as exc:
                    encounter.problem("audio", exc)
        return seconds, path, tuple(played or ())

    def _answer(self, encounter: Encounter, history: list[HistoryTurn], text: str) -> str:
        verbosity = getattr(encounter.arm, "verbosity", "concise")
        try:
            reply = self.responder.respond(history, text, verbosity=verbosity)
        except Exception as exc:
            encounter.problem("responder", exc)
            return self.fallback
        if not isinstance(reply, str) or not reply.strip():
            encounter.problem("responder", f"empty reply {reply!r}")
            return self.fallback
        return reply

    def _close(self, encounter: Encounter) -> dict[str, float]:
        self._device("eyes", lambda d: d.leds((40, 40, 40)), encounter)
        computed: dict[str, float] = {}
        transcript = encounter.transcript
        for source in (self.closure, self.min_turns):
            if source is None:
                continue
            value = source.reward(transcript)
            if value is not NO_REWARD:
                assert not isinstance(value, NoReward)
                computed[source.signal] = float(value)
        stored: dict[str, float] = {}
        try:
            for signal, value in computed.items():
                with self.lock:
                    try:
                        self.learner.reward(
                            encounter.decision_id, value, signal=signal, source="transcript"
                        )
                    except InvalidArgumentError as exc:  # expired meanwhile, say
                        encounter.problem("ledger", exc)
                        continue
                stored[signal] = value
        finally:
            now = time.monotonic()
            with self._state_lock:
                encounter._state = "closed"
                encounter.ended = time.time()
                encounter.rewards.update(stored)
                for entry in self._ballots.get(encounter.decision_id, {}).values():
                    entry[1] = now
                if self._current is encounter:
                    self._current = None
                self._last = encounter
        if self.transcripts is not None:
            try:
                with self.transcripts.open("a", encoding="utf-8") as handle:
                    handle.write(json.dumps(encounter.to_dict(), ensure_ascii=False) + "\n")
            except OSError as exc:
                encounter.problem("transcripts", exc)
        logger.info(
            "encounter %s closed: %d turns, rewards %s%s",
            encounter.decision_id,
            len(encounter.turns),
            stored,
            f", problems {encounter.problems}" if encounter.problems else "",
        )
        self.sweep()
        self.drain()
        return stored

    # -- late rewards -----------------------------------------------------------

    def _find(self, decision_id: str) -> Encounter | None:
        for encounter in (self._current, self._last):
            if encounter is not None and encounter.decision_id == decision_id:
                return encounter
        return None

    def _store(
        self, decision_id: str, values: Sequence[tuple[str, float]], source: str | None
    ) -> bool | None:
        """Write rewards now on the loop's thread; from another thread, queue them for it."""
        if threading.get_ident() != self._owner:
            with self._state_lock:
                known = decision_id in self._known
            if not known:
                raise UnknownDecisionError(
                    f"no decision in {self.learner.path} has id {decision_id!r}"
                )
            self._queue.put((decision_id, tuple(values), source))
            return None
        self.drain()
        return self._write(decision_id, values, source)

    def _write(
        self, decision_id: str, values: Sequence[tuple[str, float]], source: str | None
    ) -> bool:
        stored = False
        with self.lock:
            for signal, value in values:
                stored = self.learner.reward(decision_id, value, signal=signal, source=source)
        with self._state_lock:
            encounter = self._find(decision_id)
            if encounter is not None:
                encounter.rewards.update(dict(values))
        return stored

    def drain(self) -> int:
        """Store the rewards other threads handed in (the loop calls this); returns how many.

        A reward the ledger refuses (unknown or expired decision, a conflicting
        value) is logged and counted as a problem: its sender has moved on.
        """
        if threading.get_ident() != self._owner:
            return 0
        count = 0
        while True:
            try:
                decision_id, values, source = self._queue.get_nowait()
            except queue.Empty:
                return count
            try:
                self._write(decision_id, values, source)
            except InvalidArgumentError as exc:
                logger.warning("late reward for %s refused: %s", decision_id, exc)
                with self._state_lock:
                    self._problems += 1
            count += 1

    def rate(self, decision_id: str, rating: object, *, source: str = "tablet") -> float:
        """The visitor's rating: stores the raw ``rating`` and R_u; returns R_u.

        From another thread (a tablet server, a console) the rating is checked
        at once and stored by the loop's thread at its next step.

        Raises
        ------
        InvalidArgumentError
            A rating outside the scale, NaN or text; on the loop's thread
            also the ledger's errors for an unknown, expired or already
            differently rated decision.
        """
        if self.rating is None:
            raise InvalidArgumentError("this robot has no rating source (rating=None)")
        raw = self.rating.raw(rating)
        value = self.rating.reward(raw)
        assert not isinstance(value, NoReward)
        self._store(
            decision_id,
            [(self.rating.raw_signal, float(raw)), (self.rating.signal, float(value))],
            source,
        )
        with self._state_lock:
            self._open_ratings.discard(decision_id)
        return float(value)

    def reward(
        self, decision_id: str, value: float, *, signal: str, source: str | None = None
    ) -> bool | None:
        """Store any other reward signal for a decision; see :meth:`Learner.reward`.

        Returns whether it was stored (False: a duplicate), or None when it
        was called from another thread and queued for the loop's thread.
        """
        return self._store(decision_id, [(signal, value)], source)

    def vote(
        self, decision_id: str, voter: Hashable, success: bool, *, signal: str | None = None
    ) -> float | NoReward | None:
        """An observer's Success/Failure vote; stores the majority once it is certain.

        Returns the reward when this vote decided the ballot, None while it
        is undecided. A voter voting twice counts once.
        """
        if not self.observers:
            raise InvalidArgumentError("this robot has no observers")
        if signal is None:
            if len(self.observers) > 1:
                raise InvalidArgumentError(
                    f"name the signal: the observers vote on {', '.join(self.observers)}"
                )
            signal = next(iter(self.observers))
        if signal not in self.observers:
            raise InvalidArgumentError(
                f"no observers vote on {signal!r}; they vote on {', '.join(self.observers)}"
            )
        with self._state_lock:
            ballots = self._ballots.get(decision_id)
            if ballots is None or signal not in ballots:
                raise InvalidArgumentError(
                    f"no open ballot on {signal} for decision {decision_id!r}"
                )
            ballot: Ballot = ballots[signal][0]
            ballot.cast(voter, success)
            if ballot.outcome is None and len(ballot.votes) < ballot.voters:
                return None
            del ballots[signal]
            if not ballots:
                del self._ballots[decision_id]
            result = self.observers[signal].decide(ballot)
        logger.info("observers decided %s=%s for %s", signal, result, decision_id)
        if result is not NO_REWARD:
            assert not isinstance(result, NoReward)
            self._store(decision_id, [(signal, float(result))], "observers")
        return result

    def sweep(self) -> list[tuple[str, str, float | NoReward]]:
        """Close ballots whose ``vote_timeout`` has passed by their tie rule; returns them."""
        if self.vote_timeout is None:
            return []
        now = time.monotonic()
        due: list[tuple[str, str, Ballot]] = []
        with self._state_lock:
            for decision_id, ballots in list(self._ballots.items()):
                for signal, (ballot, closed_at) in list(ballots.items()):
                    if closed_at is not None and now - closed_at >= self.vote_timeout:
                        due.append((decision_id, signal, ballot))
                        del ballots[signal]
                if not ballots:
                    del self._ballots[decision_id]
            results = [(d, s, self.observers[s].decide(b)) for d, s, b in due]
        for decision_id, signal, result in results:
            logger.info("vote timeout: %s=%s for %s", signal, result, decision_id)
            if result is not NO_REWARD:
                assert not isinstance(result, NoReward)
                with contextlib.suppress(InvalidArgumentError):
                    self._store(decision_id, [(signal, float(result))], "observers")
        return results

    def agreement(self) -> dict[str, dict[Hashable, float]]:
        """Per observed signal, each voter's share of decided ballots agreeing with the majority."""
        with self._state_lock:
            return {signal: vote.agreement() for signal, vote in self.observers.items()}

    def _awaiting(self, encounter: Encounter) -> list[str]:
        waiting = []
        if self.rating is not None and encounter.decision_id in self._open_ratings:
            waiting.append(self.rating.signal)
        waiting += sorted(self._ballots.get(encounter.decision_id, {}))
        return waiting

    # -- state ------------------------------------------------------------------

    @property
    def current(self) -> Encounter | None:
        """The open encounter, if any."""
        return self._current

    @property
    def last(self) -> Encounter | None:
        """The encounter closed last, if any."""
        return self._last

    def status(self) -> RobotStatus:
        """The open encounter, the last one closed and counters: a thread-safe snapshot.

        ``status().last.decision_id`` is "the encounter that just ended", for a
        console that collects its rating or votes.
        """
        with self._state_lock:
            return RobotStatus(
                current=None if self._current is None else self._current._status(),
                last=None if self._last is None else self._last._status(),
                encounters=self._encounters,
                problems=self._problems,
            )

    # -- serving ----------------------------------------------------------------

    def serve(
        self,
        listener: Listener,
        *,
        silence_timeout: float = 20.0,
        poll: float = 0.5,
        stop: threading.Event | None = None,
        on_event: Callable[[str], None] | None = None,
    ) -> int:
        """Serve visitors from ``listener`` until it ends or ``stop`` is set; returns encounters.

        An :class:`~speechbandit.robot.listener.Utterance` with no open
        encounter opens one (context unknown) and greets first. An encounter
        ends on a Departure, an Arrival (a new visitor), ``silence_timeout``
        seconds without a word, or the end of input. A Rating goes to the
        last encounter, a Vote to the last closed one. Any exception (Ctrl-C
        included) closes the open encounter, storing its rewards, before it
        propagates.
        """
        for name, value in (("silence_timeout", silence_timeout), ("poll", poll)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise InvalidArgumentError(f"{name} must be positive seconds, got {value!r}")
        say = on_event or (lambda line: None)
        served = 0
        last_word = time.monotonic()
        try:
            while stop is None or not stop.is_set():
                try:
                    event = listener.listen(min(poll, silence_timeout))
                except InvalidArgumentError as exc:
                    logger.warning("input: %s", exc)
                    say(f"! {exc}")
                    continue
                self.sweep()
                self.drain()
                current = self._current
                if event is None:
                    if current is not None and time.monotonic() - last_word >= silence_timeout:
                        say(f"= silence: encounter {current.decision_id} ends")
                        self._finish(current, say)
                    continue
                if isinstance(event, EndOfInput):
                    break
                if isinstance(event, Departure):
                    if current is not None:
                        self._finish(current, say)
                elif isinstance(event, Arrival):
                    if current is not None:
                        self._finish(current, say)
                    self._open(event.context, say)
                    served += 1
                    last_word = time.monotonic()
                elif isinstance(event, Utterance):
                    if current is None:
                        current = self._open({}, say)
                        served += 1
                    reply = current.hear(event.text)
                    say(f"robot: {reply}")
                    last_word = time.monotonic()
                elif isinstance(event, Rating):
                    last = self._last if current is None else current
                    if last is None:
                        say("! no encounter to rate")
                        continue
                    try:
                        value = self.rate(last.decision_id, event.value, source="listener")
                    except InvalidArgumentError as exc:
                        say(f"! {exc}")
                    else:
                        say(f"= rated {last.decision_id}: R_u={value:g}")
                elif isinstance(event, Vote):
                    if self._last is None:
                        say("! no encounter to vote on")
                        continue
                    target = self._last.decision_id
                    try:
                        result = self.vote(target, event.voter, event.success, signal=event.signal)
                    except InvalidArgumentError as exc:
                        say(f"! {exc}")
                    else:
                        if result is None:
                            say(f"= vote by {event.voter} on {target} counted")
                        else:
                            say(f"= observers decided {target}: {result}")
        finally:
            if self._current is not None:
                self._finish(self._current, say)
        return served

    def _open(self, context: Mapping[str, Any], say: Callable[[str], None]) -> Encounter:
        encounter = self.begin(context)
        say(f"= encounter {encounter.decision_id}: arm {encounter.arm.name}")
        say(f"robot: {encounter.greet()}")
        return encounter

    def _finish(self, encounter: Encounter, say: Callable[[str], None]) -> None:
        rewards = encounter.close()
        shown = ", ".join(f"{k}={v:g}" for k, v in rewards.items()) or "none"
        say(f"= encounter {encounter.decision_id} closed: {shown}")

    def close(self) -> None:
        """Close the open encounter (storing its rewards); adapters and learner stay open."""
        if self._current is not None:
            self._current.close()
        self.drain()
        self._closed = True
