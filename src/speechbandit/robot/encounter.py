"""One visitor's interaction: its decision, turn log, problems and rewards.

An :class:`Encounter` is made by :meth:`speechbandit.robot.Robot.begin` and
talks to its robot only through the narrow :class:`EncounterHost`
interface: the robot speaks a turn, answers a visitor's words, chooses the
speech style, and stores the rewards when the encounter closes. The
encounter owns its own state (its lock guards it), so a console thread
may read :meth:`Encounter.status` while the loop talks.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal, Protocol

import attrs

from ..arms import Arm
from ..checks import check_text
from ..closable import Closable
from ..ledger import Decision
from ..rewards import Turn
from .errors import EncounterClosedError, UndecidedError
from .voice import Speech

__all__ = [
    "Encounter",
    "EncounterHost",
    "EncounterStatus",
    "HistoryTurn",
    "TurnRecord",
]

State = Literal["open", "closed"]
#: A responder's history entry: who spoke (the visitor or the robot) and what.
HistoryTurn = tuple[Literal["user", "assistant"], str]


@attrs.frozen
class TurnRecord:
    """One turn of the log: who spoke, what, when, and what the robot did with it."""

    speaker: Literal["robot", "user"]
    text: str
    #: Seconds since the encounter began.
    at: float
    #: Length of the spoken speech (None: not known).
    speech_seconds: float | None = None
    #: The WAV file written, if any.
    audio: Path | None = None
    #: Gestures the robot accepted for this turn.
    gestures: tuple[str, ...] = ()


@attrs.frozen
class EncounterStatus:
    """A snapshot of an encounter, safe to read from any thread."""

    #: The ledger's decision id ("" while the style waits for the first utterance).
    decision_id: str
    #: The arm's name ("" while undecided).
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


class EncounterHost(Protocol):
    """What an encounter needs from its robot (:class:`~speechbandit.robot.Robot` is one)."""

    def speak_turn(self, encounter: Encounter, text: str, index: int) -> Speech:
        """Speak ``text`` in the encounter's style; never raises (problems are in the result)."""
        ...

    def answer(self, encounter: Encounter, history: list[HistoryTurn], text: str) -> str:
        """The reply to the visitor's ``text`` at the encounter's verbosity."""
        ...

    def greeting(self, encounter: Encounter) -> str:
        """The proximity greeting (R1) in the encounter's verbosity."""
        ...

    def farewell(self, encounter: Encounter) -> str:
        """The robot's goodbye."""
        ...

    def choose(self, encounter: Encounter, utterance: str | None) -> Decision:
        """Choose the speech style now (the first utterance, or None at closing)."""
        ...

    def finish(self, encounter: Encounter) -> dict[str, float]:
        """Store the rewards computable at closing; returns them."""
        ...

    def encounter_closed(self, encounter: Encounter) -> None:
        """The encounter is closed: the robot moves on (and writes its transcript)."""
        ...

    def awaiting(self, decision_id: str) -> tuple[str, ...]:
        """The signals still expected for ``decision_id``."""
        ...

    def problem_noted(self, line: str) -> None:
        """An adapter failed in one of the robot's encounters."""
        ...


class Encounter(Closable):
    """One visitor's interaction: its decision, turn log, transcript, problems and rewards.

    Made by :meth:`Robot.begin`; ``with`` closes it. :meth:`close` stores
    the rewards computable at once; closing again returns them unchanged.
    """

    def __init__(
        self,
        host: EncounterHost,
        decision: Decision | None,
        *,
        speak: bool,
        context: Mapping[str, Any] | None = None,
        allowed: Iterable[Arm | str] | None = None,
        encounter_id: str = "",
    ) -> None:
        self._host = host
        #: The encounter's own id, made when the visitor approached (before any decision).
        self.encounter_id = encounter_id
        #: The arms this encounter may use (None: all), for a decision made later.
        self.allowed: list[Arm | str] | None = None if allowed is None else list(allowed)
        self._decision = decision
        #: What was known when the visitor approached (before a late decision).
        self.approach_context: dict[str, Any] = dict(context or {})
        self.speak = speak
        self._start = time.monotonic()
        self.started: float = time.time()
        self.ended: float | None = None
        self.turns: list[TurnRecord] = []
        #: Adapter failures, as "<adapter>: <error>" lines.
        self.problems: list[str] = []
        #: Reward signals stored for this encounter, and their values.
        self.rewards: dict[str, float] = {}
        #: Whether the talk was cut (Ctrl-C, a crash) rather than ended by the visitor.
        self.interrupted = False
        self._state: State = "open"
        self._lock = threading.RLock()

    def __repr__(self) -> str:
        arm = self._decision.arm.name if self._decision is not None else "undecided"
        turns = len(self.turns)
        return f"Encounter({self.decision_id or '-'}, arm={arm}, {self._state}, {turns} turns)"

    # -- what it is -------------------------------------------------------------

    @property
    def decided(self) -> bool:
        """Whether the speech style is chosen (at once, or at the first utterance)."""
        return self._decision is not None

    @property
    def decision(self) -> Decision:
        """The ledger's decision; :class:`UndecidedError` before the style is chosen."""
        if self._decision is None:
            raise UndecidedError(
                "this encounter's speech style is chosen at the visitor's first utterance"
            )
        return self._decision

    @property
    def decision_id(self) -> str:
        """The ledger's id of this encounter's decision ("" while undecided)."""
        return "" if self._decision is None else self._decision.id

    @property
    def arm(self) -> Arm:
        """The speech style of every turn (:class:`UndecidedError` before it is chosen)."""
        return self.decision.arm

    @property
    def context(self) -> dict[str, Any]:
        """The context the decision was made in (the approach context while undecided)."""
        if self._decision is None:
            return dict(self.approach_context)
        return dict(self._decision.context)

    @property
    def state(self) -> State:
        """``"open"`` until :meth:`close`."""
        return self._state

    @property
    def transcript(self) -> list[Turn]:
        """The turns as :class:`~speechbandit.rewards.Turn` values, for the reward sources."""
        with self._lock:
            return [Turn(t.speaker, t.text) for t in self.turns]

    @property
    def history(self) -> list[HistoryTurn]:
        """The turns as a responder's ``(role, text)`` history."""
        with self._lock:
            return [("user" if t.speaker == "user" else "assistant", t.text) for t in self.turns]

    # -- talking ----------------------------------------------------------------

    def _check_open(self) -> None:
        if self._state != "open":
            raise EncounterClosedError(f"encounter {self.decision_id or '-'} is closed")

    def greet(self, text: str | None = None) -> str:
        """Speak the proximity greeting (R1) in the arm's style; returns what was said."""
        self._check_open()
        return self.say(self._host.greeting(self) if text is None else text)

    def farewell(self) -> str:
        """Say the persona's goodbye as a robot turn; returns it."""
        self._check_open()
        return self.say(self._host.farewell(self))

    def say(self, text: str) -> str:
        """Speak ``text`` as a robot turn: in the arm's style, with gestures."""
        self._check_open()
        text = check_text("the robot's text", text).strip()
        at = time.monotonic() - self._start
        speech = self._host.speak_turn(self, text, len(self.turns))
        for line in speech.problems:
            self.problem(line)
        self._append(
            TurnRecord("robot", text, at, speech.seconds, speech.audio, tuple(speech.gestures))
        )
        return text

    def hear(self, text: str, *, reply: bool = True) -> str | None:
        """Log the visitor's turn and, unless ``reply=False``, answer it; returns the reply."""
        self._check_open()
        text = check_text("the visitor's text", text).strip()
        history = self.history
        self._append(TurnRecord("user", text, time.monotonic() - self._start))
        if self._decision is None:
            self._decided(self._host.choose(self, text))
        if not reply:
            return None
        return self.say(self._host.answer(self, history, text))

    def _decided(self, decision: Decision) -> None:
        with self._lock:
            self._decision = decision

    def _append(self, record: TurnRecord) -> None:
        with self._lock:
            self.turns.append(record)

    def problem(self, adapter: str, error: BaseException | str | None = None) -> None:
        """Record that ``adapter`` failed; the encounter goes on without it.

        ``problem("synthesizer", exc)`` or a ready line ``problem("synthesizer: down")``.
        """
        if error is None:
            line = adapter
        else:
            message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
            line = f"{adapter}: {message}"
        with self._lock:
            self.problems.append(line)
        self._host.problem_noted(line)

    def stored(self, rewards: Mapping[str, float]) -> None:
        """Note rewards the ledger stored for this encounter (the robot calls this)."""
        with self._lock:
            self.rewards.update(rewards)

    # -- closing ----------------------------------------------------------------

    def close(self, *, interrupted: bool = False) -> dict[str, float]:  # type: ignore[override]
        """End the encounter and store the rewards computable now; returns them.

        Closing a closed encounter changes nothing and returns the same rewards.
        ``interrupted=True`` (the loop stopped mid-talk: Ctrl-C, a crash)
        stores only the successes the cut transcript already shows (a
        goodbye said, the turns reached), never a failure the visitor did
        not cause: a rating may still come (after a restart too), and a
        learning signal that only this run could give is closed as missing
        data (``expired="no_reward"``).
        """
        with self._lock:
            if self._state == "closed":
                return dict(self.rewards)
            self.interrupted = bool(interrupted)
        if self._decision is None:  # the visitor never spoke: decide with what is known
            self._decided(self._host.choose(self, None))
        try:
            computed = self._host.finish(self)
        finally:
            with self._lock:
                self._state = "closed"
                self.ended = time.time()
            self._host.encounter_closed(self)
        return computed

    # -- reading ----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The encounter as JSON-ready data: decision, arm, context, turns, problems, rewards."""
        with self._lock:
            return {
                "decision_id": self.decision_id,
                "arm": "" if self._decision is None else self._decision.arm.name,
                "context": self.context,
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
                "interrupted": self.interrupted,
            }

    def status(self) -> EncounterStatus:
        """A snapshot of this encounter (thread-safe)."""
        awaiting = self._host.awaiting(self.decision_id) if self._decision is not None else ()
        with self._lock:
            return EncounterStatus(
                decision_id=self.decision_id,
                arm="" if self._decision is None else self._decision.arm.name,
                context=self.context,
                state=self._state,
                started=self.started,
                ended=self.ended,
                turns=len(self.turns),
                rewards=dict(self.rewards),
                awaiting=tuple(awaiting),
                problems=tuple(self.problems),
            )
