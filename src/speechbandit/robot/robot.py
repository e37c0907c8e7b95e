"""The robot: one :class:`~speechbandit.robot.Encounter` per visitor, rewards joined later.

A :class:`Robot` wires a :class:`~speechbandit.Learner` (the policy behind
its ledger), a :class:`~speechbandit.robot.Voice` (how its words reach the
visitor), a responder, a :class:`~speechbandit.robot.Persona` and the
study's reward sources. Per visitor:

1. :meth:`Robot.begin` opens the :class:`Encounter` and chooses the speech
   style (the learner picks an arm, with whatever context is known); with
   a ``context_source`` the style is chosen at the visitor's first
   utterance instead, after the source has been asked again;
2. :meth:`Encounter.greet` speaks the proximity greeting (R1), and
   :meth:`Encounter.hear` answers each user turn: the arm's verbosity goes
   to the responder, its rate and the words to the voice; every turn is logged;
3. :meth:`Encounter.close` ends it and stores the rewards computable at
   once (R_c from the transcript, R_t from the turn log);
4. late rewards (the tablet's rating, observers' votes) arrive whenever
   they come, through :meth:`Robot.rate`, :meth:`Robot.vote` and
   :meth:`Robot.reward`, from any thread (the learner is thread-safe),
   while the next visitor is served. Every reward stored goes to the
   observers registered with :meth:`Robot.observe_rewards`.

An adapter that fails (the robot unplugged, the TTS down, the model
unreachable) degrades the encounter: the failure is logged (``logging`` and
:attr:`Encounter.problems`) and the encounter goes on without it.

Examples
--------
>>> import tempfile, pathlib
>>> from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
>>> from speechbandit.robot import Robot
>>> path = pathlib.Path(tempfile.mkdtemp()) / "mall.db"
>>> policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=3), pulls_per_arm=5, seed=3)
>>> learner = Learner.open(path, policy, learn_from="R_u")
>>> robot = Robot(learner, voice=lambda turn: None)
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
import numbers
import os
import threading
import time
from collections.abc import Callable, Hashable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import attrs

from ..adapters.gpt.template import is_japanese
from ..adapters.speech import SpeakingRates
from ..arms import Arm
from ..checks import check_text, number
from ..closable import Closable
from ..context import ContextSource
from ..errors import ClosedError, InvalidArgumentError, InvalidRewardError, InvalidStateError
from ..ledger import Decision, Learner
from ..ledger.ids import DecisionIds
from ..protocols import NO_REWARD, NoReward
from ..rewards import (
    CompositeReward,
    ConversationClosure,
    GradedRating,
    MajorityVote,
    MinTurns,
    UserRating,
)
from ._reward_sources import (
    RecordedReward,
    VoteOutcome,
    _PendingBallot,
    check_composites,
    check_reachable,
    check_sources,
)
from .audio import AudioSink
from .encounter import Encounter, EncounterStatus, HistoryTurn
from .listener import Listener
from .loop import _SECONDS, SilenceTimeouts, _Server
from .persona import NEUTRAL_PERSONA, Persona
from .voice import EncounterAware, RobotTurn, SotaVoice, Speech, SynthesizerVoice, Voice, as_voice

if TYPE_CHECKING:
    from ..adapters.gpt import Responder
    from ..adapters.speech import Synthesizer
    from ..protocols import Driver

__all__ = [
    "DEFAULT_FALLBACK",
    "DEFAULT_GREETINGS",
    "RecordedReward",
    "Robot",
    "RobotStatus",
    "SilenceTimeouts",
    "VoteOutcome",
]

logger = logging.getLogger("speechbandit.robot")

#: The neutral persona's proximity greeting (R1), per verbosity.
DEFAULT_GREETINGS: Final[Mapping[str, str]] = dict(NEUTRAL_PERSONA.greetings["en"])
#: What the robot says when its responder fails.
DEFAULT_FALLBACK: Final = "Sorry, I cannot answer that right now."


@attrs.frozen
class RobotStatus:
    """What the robot is doing: the open encounter, the last one closed, and counts."""

    current: EncounterStatus | None
    last: EncounterStatus | None
    encounters: int
    problems: int


def _build_voice(
    voice: Voice | Callable[[RobotTurn], object] | None,
    synthesizer: Synthesizer | None,
    audio: AudioSink | None,
    driver: Driver | None,
    gesture_limit: int,
) -> Voice | None:
    if voice is not None:
        if synthesizer is not None or audio is not None or driver is not None:
            raise InvalidArgumentError(
                "give either 'voice' or synthesizer/audio/driver: a voice speaks for itself "
                "(wrap them in SynthesizerVoice and SotaVoice to combine)"
            )
        return as_voice(voice)
    if audio is not None and synthesizer is None:
        raise InvalidArgumentError("'audio' plays what a synthesizer made: give 'synthesizer' too")
    sound = None if synthesizer is None else SynthesizerVoice(synthesizer, audio)
    if driver is not None:
        return SotaVoice(driver, sound, gesture_limit=gesture_limit)
    return sound


class Robot(Closable):
    """A robot that learns how to speak: the learner, its voice and the reward sources.

    Parameters
    ----------
    learner : Learner
        The policy behind its ledger; the robot does not close it.
    responder : Responder, optional
        Answers each user turn at the arm's verbosity
        (:class:`~speechbandit.adapters.gpt.TemplateResponder`, ``OpenAIResponder``);
        default: the persona's template responder.
    voice : Voice or function, optional
        Speaks each robot turn (:class:`RobotTurn`: its text, arm, rate and
        verbosity); a function of the turn will do. None: text only, or the
        voice made from ``synthesizer``, ``audio`` and ``driver``.
    synthesizer, audio, driver : optional
        Shorthands for ``voice=SotaVoice(driver, SynthesizerVoice(synthesizer, audio))``.
    rates : SpeakingRates
        Rate level to TTS multiplier (the study's 0.80/1.20/1.60 by default).
    closure, min_turns : optional
        R_c from the transcript and R_t from the turn log, stored when an
        encounter closes; None leaves the signal to other sources.
    rating : UserRating or GradedRating, optional
        R_u (or the graded rating) and the raw ``rating`` signal from
        :meth:`rate`; None: no tablet.
    composites : sequence of CompositeReward
        Rewards combined from others (``0.5 R_u + 0.5 R_t``), stored under
        their own signal once their inputs are in (``missing="wait"``), or
        once nothing more is awaited for the decision (``"skip"``, ``"failure"``).
    observers : sequence of MajorityVote
        Observers' votes per signal (:meth:`vote`); each signal once, and not
        also computed from the transcript under the same name.
    vote_timeout : float, optional
        Seconds after an encounter closes after which an undecided ballot is
        closed by its tie rule (see :meth:`sweep`); None: wait for every voter.
    persona : Persona
        Name, place, greeting, farewell and knowledge base (:data:`NEUTRAL_PERSONA`).
    greetings : mapping of verbosity to text, optional
        Overrides the persona's proximity greeting (R1) in its language.
    fallback : str
        What the robot says when the responder fails.
    gesture_limit : int
        The most gestures per robot turn (with a ``driver``).
    transcripts : path, optional
        A JSON Lines file to which every closed encounter is appended
        (:meth:`Encounter.to_dict`); its folder must exist.
    context_source : ContextSource, optional
        Asked when a visitor approaches and again with their first
        utterance; the speech style is then chosen, with the merged context
        (the later answer wins per key), and logged with the decision.
    external_signals : iterable of str
        Reward signals fed from elsewhere (:meth:`reward`, another writer
        of the store, a script after the session), declared so that a
        learner may learn from one of them.

    Raises
    ------
    InvalidArgumentError
        Also when the learner's ``learn_from`` is a signal that none of the
        sources gives and that is not declared in ``external_signals``:
        the policy would never learn.

    Notes
    -----
    Threads: the learner is thread-safe, so :meth:`rate`, :meth:`vote`,
    :meth:`reward` and :meth:`status` may be called from any thread (a
    tablet server, a console) while the loop serves visitors; each stores
    at once.
    """

    def __init__(
        self,
        learner: Learner,
        *,
        responder: Responder | None = None,
        voice: Voice | Callable[[RobotTurn], object] | None = None,
        synthesizer: Synthesizer | None = None,
        audio: AudioSink | None = None,
        driver: Driver | None = None,
        rates: SpeakingRates | None = None,
        closure: ConversationClosure | None = ConversationClosure(),  # noqa: B008
        min_turns: MinTurns | None = MinTurns(2),  # noqa: B008
        rating: UserRating | GradedRating | None = UserRating(),  # noqa: B008
        observers: Sequence[MajorityVote] = (),
        composites: Sequence[CompositeReward] = (),
        vote_timeout: float | None = None,
        persona: Persona = NEUTRAL_PERSONA,
        greetings: Mapping[str, str] | None = None,
        fallback: str = DEFAULT_FALLBACK,
        gesture_limit: int = 3,
        transcripts: str | os.PathLike[str] | None = None,
        context_source: ContextSource | None = None,
        external_signals: Iterable[str] = (),
    ) -> None:
        if not isinstance(learner, Learner):
            raise InvalidArgumentError(f"'learner' must be a Learner, got {learner!r}")
        if not isinstance(persona, Persona):
            raise InvalidArgumentError(f"'persona' must be a Persona, got {persona!r}")
        if responder is not None and not callable(getattr(responder, "respond", None)):
            raise InvalidArgumentError(f"'responder' must have respond(), got {responder!r}")
        gesture_limit = int(number(integer=True, low=1)("gesture_limit", gesture_limit))
        built = _build_voice(voice, synthesizer, audio, driver, gesture_limit)
        if rates is not None and not isinstance(rates, SpeakingRates):
            raise InvalidArgumentError(f"'rates' must be SpeakingRates, got {rates!r}")
        self.observers = check_sources(closure, min_turns, rating, observers)
        self.composites = check_composites(self.observers, composites, closure, min_turns, rating)
        self.external_signals = check_reachable(
            self.observers,
            self.composites,
            learner.learn_from,
            external_signals,
            closure,
            min_turns,
            rating,
        )
        if vote_timeout is not None:
            vote_timeout = _SECONDS("vote_timeout", vote_timeout)
        if greetings is not None:
            if not isinstance(greetings, Mapping) or not greetings:
                raise InvalidArgumentError("'greetings' must map verbosity levels to texts")
            persona = attrs.evolve(persona, greetings={persona.language: dict(greetings)})
        if context_source is not None and not isinstance(context_source, ContextSource):
            raise InvalidArgumentError(
                f"'context_source' must have context(utterance=None), got {context_source!r}"
            )
        self.learner = learner
        self.persona = persona
        self.responder: Responder = persona.responder() if responder is None else responder
        self._owns_responder = responder is None
        self.voice: Voice | None = built
        self.rates = SpeakingRates() if rates is None else rates
        self.closure = closure
        self.min_turns = min_turns
        self.rating = rating
        self.vote_timeout: float | None = vote_timeout
        self.fallback = check_text("fallback", fallback).strip()
        self.gesture_limit = gesture_limit
        self.transcripts = None if transcripts is None else Path(transcripts)
        self.context_source = context_source
        self._lock = threading.Lock()  # the robot's own state: encounters, ballots, counters
        self._current: Encounter | None = None
        self._last: Encounter | None = None
        self._recent: dict[str, Encounter] = {}
        self._encounters = 0
        self._problems = 0
        self._ballots: dict[str, dict[str, _PendingBallot]] = {}
        self._open_ratings: set[str] = set()
        self._watchers: list[Callable[[RecordedReward], None]] = []
        self._closed = False
        self._visit_ids = DecisionIds()  # names the turns spoken before a decision
        #: The store's last decision by this robot when it started (a resumed run): a
        #: Rating before this run's first encounter goes to it (see :meth:`serve`).
        self.previous_decision_id: str | None = self._previous(learner)

    @staticmethod
    def _previous(learner: Learner) -> str | None:
        """The store's last decision by this robot, made before it started (a resumed run)."""
        ids = learner.decision_ids()
        for decision_id in reversed(ids[-64:]):
            if learner.decision(decision_id).robot_id == learner.robot_id:
                return decision_id
        return None

    def __repr__(self) -> str:
        return f"Robot({self.learner.path.name}, {self._encounters} encounters)"

    # -- the encounter ----------------------------------------------------------

    def begin(
        self,
        context: Mapping[str, Any] | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
        speak: bool = True,
    ) -> Encounter:
        """A visitor came near: open the encounter and (without a context source) decide.

        Parameters
        ----------
        context : mapping, optional
            What is known now (crowd, group...), JSON-ready. A context
            source's answers are merged over it.
        allowed : iterable of arms, optional
            Restrict this choice.
        speak : bool
            False skips the voice for this encounter (text only).

        Raises
        ------
        InvalidStateError
            An encounter is still open (close it first).
        ClosedError
            The robot is closed.
        """
        if self._closed:
            raise ClosedError("this robot is closed", component="robot")
        if context is not None and not isinstance(context, Mapping):
            raise InvalidArgumentError(f"'context' must be a mapping, got {context!r}")
        with self._lock:
            if self._current is not None:
                raise InvalidStateError(
                    f"encounter {self._current.decision_id or '(undecided)'} is still open; "
                    "close it first"
                )
        known = dict(context or {})
        decision: Decision | None = None
        if self.context_source is None:
            decision = self.learner.decide(known or None, allowed=allowed)
        else:
            known.update(self._ask_context(None))
        encounter = Encounter(
            self,
            decision,
            speak=bool(speak),
            context=known,
            allowed=allowed,
            encounter_id=f"visit-{self._visit_ids.next(time.time())}",
        )
        with self._lock:
            self._current = encounter
            self._encounters += 1
        if decision is not None:
            self._opened(decision)
        if isinstance(self.voice, EncounterAware) and speak:
            for line in self._guard(lambda v: v.encounter_started(encounter.decision_id)):
                encounter.problem(line)
        return encounter

    def _guard(self, action: Callable[[Any], tuple[str, ...]]) -> tuple[str, ...]:
        try:
            return tuple(action(self.voice))
        except Exception as exc:
            return (f"voice: {type(exc).__name__}: {exc}",)

    def _ask_context(self, utterance: str | None) -> dict[str, Any]:
        assert self.context_source is not None
        try:
            found = self.context_source.context(utterance)
        except Exception as exc:  # a sensor down: decide with what is known
            logger.warning("context source failed: %s", exc)
            with self._lock:
                self._problems += 1
            return {}
        if not isinstance(found, Mapping):
            logger.warning("context source returned %r, not a mapping", found)
            return {}
        return dict(found)

    def _opened(self, decision: Decision) -> None:
        with self._lock:
            if self.rating is not None:
                self._open_ratings.add(decision.id)
            if self.observers:
                self._ballots[decision.id] = {
                    signal: _PendingBallot(vote.ballot()) for signal, vote in self.observers.items()
                }
        logger.info(
            "encounter %s: arm %s, context %s", decision.id, decision.arm.name, decision.context
        )

    # -- EncounterHost: what an encounter asks of its robot ---------------------

    def choose(self, encounter: Encounter, utterance: str | None) -> Decision:
        """Choose the encounter's speech style now, with the merged context (late decisions)."""
        context = dict(encounter.approach_context)
        if self.context_source is not None and utterance is not None:
            context.update(self._ask_context(utterance))
        decision = self.learner.decide(context or None, allowed=encounter.allowed)
        self._opened(decision)
        return decision

    def speak_turn(self, encounter: Encounter, text: str, index: int) -> Speech:
        """Hand one robot turn to the voice; failures become problems."""
        if self.voice is None or not encounter.speak:
            return Speech()
        arm: Any = encounter.arm if encounter.decided else None
        try:
            rate = self.rates.for_arm(arm) if arm is not None else self.rates.get("normal")
        except InvalidArgumentError:  # an arm without a rate level
            rate = None
        turn = RobotTurn(
            text,
            arm,
            rate,
            encounter.decision_id,
            index,
            encounter_id=encounter.encounter_id,
            language="ja" if is_japanese(text) else "en",
        )
        try:
            return self.voice.speak(turn) or Speech()
        except Exception as exc:  # the voice failed: the turn goes on silently
            return Speech(problems=(f"voice: {type(exc).__name__}: {exc}",))

    def answer(self, encounter: Encounter, history: list[HistoryTurn], text: str) -> str:
        """The responder's reply at the arm's verbosity, or the fallback line."""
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

    def greeting(self, encounter: Encounter) -> str:
        """The persona's greeting at the arm's verbosity (concise before the style is chosen)."""
        verbosity = getattr(encounter.arm, "verbosity", None) if encounter.decided else None
        return self.persona.greeting(verbosity)

    def farewell(self, encounter: Encounter) -> str:
        """The persona's goodbye."""
        return self.persona.farewell()

    def problem_noted(self, line: str) -> None:
        """Count an adapter failure (and log it)."""
        logger.warning("encounter degraded: %s", line)
        with self._lock:
            self._problems += 1

    def finish(self, encounter: Encounter) -> dict[str, float]:
        """Compute R_c and R_t on the turn log and store them; returns what was stored.

        An interrupted encounter stores only the successes the cut cannot
        have changed (a goodbye said, the turns reached; more talk would not
        undo them), never a failure the visitor did not cause; its learning
        signal, if only this run could give it (the transcript's, the
        observers') and it is not in, closes as missing data; a rating or an
        external signal may still come.
        """
        stored = self._transcript_rewards(encounter)
        if encounter.interrupted:
            self._interrupted(encounter, stored)
        return stored

    def _transcript_rewards(self, encounter: Encounter) -> dict[str, float]:
        transcript = encounter.transcript
        stored: dict[str, float] = {}
        for source in (self.closure, self.min_turns):
            if source is None:
                continue
            value = source.reward(transcript)
            if value is NO_REWARD:
                continue
            assert not isinstance(value, NoReward)
            if encounter.interrupted and value < 1.0:
                continue  # the talk was cut: a failure is not known
            try:
                self._store(encounter.decision_id, [(source.signal, float(value))], "transcript")
            except InvalidArgumentError as exc:  # expired meanwhile, say
                encounter.problem("ledger", exc)
                continue
            stored[source.signal] = float(value)
        return stored

    def _interrupted(self, encounter: Encounter, stored: Mapping[str, float]) -> None:
        learning = self.learner.learn_from
        lost = {s.signal for s in (self.closure, self.min_turns) if s is not None}
        lost = (lost | set(self.observers)) - set(stored)
        if learning in lost:
            with self._lock:
                self._ballots.pop(encounter.decision_id, None)
            try:
                self.learner.reward(encounter.decision_id, NO_REWARD)
            except InvalidArgumentError as exc:
                encounter.problem("ledger", exc)
        logger.warning(
            "encounter %s interrupted: no failure computed from the cut talk%s",
            encounter.decision_id,
            f"; {learning} closed as missing data"
            if learning in lost
            else ""
            if learning in stored
            else f"; {learning} may still be given (after a restart too)",
        )

    def encounter_closed(self, encounter: Encounter) -> None:
        """The encounter closed: start its ballots' clocks, write its transcript, move on."""
        if isinstance(self.voice, EncounterAware) and encounter.speak:
            for line in self._guard(lambda v: v.encounter_ended(encounter.decision_id)):
                encounter.problem(line)
        now = time.monotonic()
        with self._lock:
            for pending in self._ballots.get(encounter.decision_id, {}).values():
                pending.closed_at = now
            if self._current is encounter:
                self._current = None
            self._last = encounter
            self._recent[encounter.decision_id] = encounter
            while len(self._recent) > 16:  # late rewards rarely reach further back
                del self._recent[next(iter(self._recent))]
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
            encounter.rewards,
            f", problems {encounter.problems}" if encounter.problems else "",
        )
        self.sweep()
        if encounter.decided:
            with contextlib.suppress(InvalidArgumentError):
                self._combine(encounter.decision_id)

    def awaiting(self, decision_id: str) -> tuple[str, ...]:
        """The signals still expected for a decision: the rating, open ballots."""
        with self._lock:
            return self._awaiting_locked(decision_id)

    def _awaiting_locked(self, decision_id: str) -> tuple[str, ...]:
        waiting = []
        if self.rating is not None and decision_id in self._open_ratings:
            waiting.append(self.rating.signal)
        waiting += sorted(self._ballots.get(decision_id, {}))
        return tuple(waiting)

    # -- late rewards -----------------------------------------------------------

    def observe_rewards(self, callback: Callable[[RecordedReward], None]) -> None:
        """Call ``callback`` with every reward the robot hands to the ledger, from any source.

        It runs on the thread that stored the reward; an exception in it is
        logged and does not undo the reward.
        """
        if not callable(callback):
            raise InvalidArgumentError(f"'callback' must be callable, got {callback!r}")
        with self._lock:
            self._watchers.append(callback)

    def _store(
        self, decision_id: str, values: Sequence[tuple[str, float]], source: str | None
    ) -> bool:
        """Write rewards to the ledger (thread-safe), note them, tell the observers."""
        stored = False
        records = []
        for signal, value in values:
            done = self.learner.reward(decision_id, value, signal=signal, source=source)
            stored = stored or done
            records.append(
                RecordedReward(
                    decision_id,
                    signal,
                    float(value),
                    source,
                    done,
                    signal == self.learner.learn_from,
                )
            )
        with self._lock:
            encounter = self._recent.get(decision_id)
            current = self._current
            watchers = list(self._watchers)
        if encounter is None and current is not None and current.decision_id == decision_id:
            encounter = current
        if encounter is not None:
            encounter.stored(dict(values))
        for record in records:
            for watcher in watchers:
                try:
                    watcher(record)
                except Exception:
                    logger.exception("a reward observer failed on %s", record)
        self._combine(decision_id)
        return stored

    def _combine(self, decision_id: str) -> None:
        """Store each composite whose inputs are in (or that waits for nothing more)."""
        if not self.composites:
            return
        rewards = self.learner.decision(decision_id).rewards
        values = {signal: record.value for signal, record in rewards.items()}
        with self._lock:
            settled = not self._awaiting_locked(decision_id) and (
                self._current is None or self._current.decision_id != decision_id
            )
        for composite in self.composites:
            if composite.signal in values:
                continue
            missing = composite.missing(values)
            if missing and (composite.missing_rule == "wait" or not settled):
                continue
            value = composite.reward(values)
            if isinstance(value, float):
                with contextlib.suppress(InvalidArgumentError):
                    self._store(decision_id, [(composite.signal, value)], "composite")

    def rate(self, decision_id: str, rating: object, *, source: str = "tablet") -> float:
        """The visitor's rating: stores the raw ``rating`` and R_u; returns R_u.

        Raises
        ------
        InvalidArgumentError
            A rating outside the scale, NaN or text, and the ledger's errors
            for an unknown, expired or already differently rated decision.
        """
        if self.rating is None:
            raise InvalidArgumentError("this robot has no rating source (rating=None)")
        raw = self.rating.raw(rating)
        value = self.rating.reward(raw)
        assert not isinstance(value, NoReward)
        with self._lock:
            was_open = decision_id in self._open_ratings
            self._open_ratings.discard(decision_id)
        try:
            self._store(
                decision_id,
                [(self.rating.raw_signal, float(raw)), (self.rating.signal, float(value))],
                source,
            )
        except BaseException:
            if was_open:
                with self._lock:
                    self._open_ratings.add(decision_id)
            raise
        return float(value)

    def reward(
        self, decision_id: str, value: float, *, signal: str, source: str | None = None
    ) -> bool:
        """Store any other reward signal for a decision, at once; see :meth:`Learner.reward`.

        Returns True when stored, False when this exact value was stored
        already (a duplicate delivery: nothing changed), as the learner does.
        """
        signal = check_text("signal", signal)
        try:
            return self._store(decision_id, [(signal, value)], source)
        except InvalidRewardError as exc:
            if isinstance(value, numbers.Real) and not isinstance(value, bool) and 1 < value <= 100:
                raise InvalidRewardError(
                    f"{exc}; a rating is not a reward: give it as robot.rate(decision_id, "
                    f"{value!r}) (UserRating turns it into R_u), or store it raw with "
                    f"signal='rating'"
                ) from None
            raise

    def _observed(self, signal: str | None) -> str:
        if not self.observers:
            raise InvalidArgumentError("this robot has no observers")
        if signal is None:
            if len(self.observers) > 1:
                raise InvalidArgumentError(
                    f"name the signal: the observers vote on {', '.join(self.observers)}"
                )
            return next(iter(self.observers))
        if signal not in self.observers:
            raise InvalidArgumentError(
                f"no observers vote on {signal!r}; they vote on {', '.join(self.observers)}"
            )
        return signal

    def vote(
        self, decision_id: str, voter: Hashable, success: bool, *, signal: str | None = None
    ) -> VoteOutcome:
        """An observer's Success/Failure vote; stores the majority once it is certain.

        Returns the ballot's state after this vote (:class:`VoteOutcome`). A
        voter voting twice counts once.
        """
        signal = self._observed(signal)
        with self._lock:
            pending = self._ballots.get(decision_id, {}).get(signal)
            if pending is None:
                raise InvalidArgumentError(
                    f"no open ballot on {signal} for decision {decision_id!r}"
                )
            ballot = pending.ballot
            counted = ballot.cast(voter, success)
            if ballot.outcome is None and len(ballot.votes) < ballot.voters:
                return VoteOutcome(decision_id, signal, counted, len(ballot.votes), False, None)
            self._drop_ballot(decision_id, signal)
            result = self.observers[signal].decide(ballot)
        logger.info("observers decided %s=%s for %s", signal, result, decision_id)
        if result is not NO_REWARD:
            assert not isinstance(result, NoReward)
            self._store(decision_id, [(signal, float(result))], "observers")
        return VoteOutcome(decision_id, signal, counted, len(ballot.votes), True, result)

    def _drop_ballot(self, decision_id: str, signal: str) -> None:
        ballots = self._ballots[decision_id]
        del ballots[signal]
        if not ballots:
            del self._ballots[decision_id]

    def sweep(self) -> list[VoteOutcome]:
        """Close ballots whose ``vote_timeout`` has passed by their tie rule; returns them."""
        if self.vote_timeout is None:
            return []
        now = time.monotonic()
        results: list[VoteOutcome] = []
        with self._lock:
            for decision_id, ballots in list(self._ballots.items()):
                for signal, pending in list(ballots.items()):
                    if pending.closed_at is None or now - pending.closed_at < self.vote_timeout:
                        continue
                    self._drop_ballot(decision_id, signal)
                    result = self.observers[signal].decide(pending.ballot)
                    votes = len(pending.ballot.votes)
                    results.append(VoteOutcome(decision_id, signal, False, votes, True, result))
        for outcome in results:
            logger.info(
                "vote timeout: %s=%s for %s", outcome.signal, outcome.reward, outcome.decision_id
            )
            if isinstance(outcome.reward, float):
                with contextlib.suppress(InvalidArgumentError):
                    self._store(
                        outcome.decision_id, [(outcome.signal, outcome.reward)], "observers"
                    )
        return results

    def agreement(self) -> dict[str, dict[Hashable, float]]:
        """Per observed signal, each voter's share of decided ballots agreeing with the majority."""
        with self._lock:
            return {signal: vote.agreement() for signal, vote in self.observers.items()}

    # -- state ------------------------------------------------------------------

    @property
    def current(self) -> Encounter | None:
        """The open encounter, if any."""
        return self._current

    @property
    def last(self) -> Encounter | None:
        """The encounter closed last, if any."""
        return self._last

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._closed

    def status(self) -> RobotStatus:
        """The open encounter, the last one closed and counters: a thread-safe snapshot.

        ``status().last.decision_id`` is "the encounter that just ended", for a
        console that collects its rating or votes.
        """
        with self._lock:
            current, last = self._current, self._last
            encounters, problems = self._encounters, self._problems
        return RobotStatus(
            current=None if current is None else current.status(),
            last=None if last is None else last.status(),
            encounters=encounters,
            problems=problems,
        )

    # -- serving ----------------------------------------------------------------

    def serve(
        self,
        listener: Listener,
        *,
        silence_timeout: SilenceTimeouts | float = SilenceTimeouts(),  # noqa: B008
        poll: float = 0.5,
        stop: threading.Event | None = None,
        on_event: Callable[[str], None] | None = None,
    ) -> int:
        """Serve visitors from ``listener`` until it ends or ``stop`` is set; returns encounters.

        An :class:`~speechbandit.robot.listener.Utterance` with no open
        encounter opens one (context unknown) and greets first. An encounter
        ends on a Departure, an Arrival (a new visitor), silence (per phase:
        :class:`SilenceTimeouts`; one number for every phase), or the end of
        input. A Rating goes to the open encounter (which stays open) or
        else the last one; a Vote to the last closed one. Any exception
        (Ctrl-C included) closes the open encounter as interrupted
        (:meth:`Encounter.close`: nothing is computed from the cut talk)
        before it propagates. A Rating before any encounter of this run
        goes to :attr:`previous_decision_id`, the store's last decision (a
        visitor interrupted by a restart is rated, or told expired).
        """
        return _Server(self, listener, silence_timeout, poll, stop, on_event).run()

    def close(self) -> None:
        """Close the open encounter (storing its rewards), and the template responder it made.

        The learner and the adapters given to it stay open; closing twice does nothing.
        """
        if self._closed:
            return
        current = self._current
        if current is not None:
            current.close()
        self._closed = True
        if self._owns_responder:
            close = getattr(self.responder, "close", None)
            if callable(close):
                close()
