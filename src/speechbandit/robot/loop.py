"""The loop of :meth:`Robot.serve <speechbandit.robot.Robot.serve>`: listen, hand each event on.

:class:`SilenceTimeouts` is how long it waits for the visitor's next word.
Re-exported by :mod:`speechbandit.robot.robot`.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import attrs

from .._predictions import rounded
from ..checks import number
from ..errors import InvalidArgumentError
from ..protocols import NO_REWARD, NoReward
from ..rewards import ConversationClosure
from .encounter import Encounter
from .listener import Arrival, Departure, EndOfInput, Listener, Rating, Utterance, Vote

if TYPE_CHECKING:
    from .robot import Robot

__all__ = ["SilenceTimeouts"]

logger = logging.getLogger("speechbandit.robot")

_SECONDS = number(low=0, low_open=True)


def _first(value: object) -> float:
    return float(_SECONDS("first", value))


def _between(value: object) -> float:
    return float(_SECONDS("between", value))


def _after(value: object) -> float:
    return float(_SECONDS("after", value))


@attrs.frozen
class SilenceTimeouts:
    """How long the loop waits for the visitor's next word before the encounter ends.

    Three phases, each in seconds: ``first``, from the greeting to the
    visitor's first utterance (a passer-by who never answers); ``between``,
    between turns (the visitor thinks, or the robot's long answer ends);
    ``after``, once the visitor has said goodbye or rated on the tablet
    (they may still ask one more thing). A rating, like a word, keeps the
    encounter open. The defaults and where they come from are in
    docs/robot.md.
    """

    first: float = attrs.field(default=15.0, converter=_first)
    between: float = attrs.field(default=20.0, converter=_between)
    after: float = attrs.field(default=15.0, converter=_after)

    @classmethod
    def of(cls, value: SilenceTimeouts | float) -> SilenceTimeouts:
        """``value`` itself, or one number for every phase."""
        if isinstance(value, SilenceTimeouts):
            return value
        seconds = _SECONDS("silence_timeout", value)
        return cls(seconds, seconds, seconds)

    def shortest(self) -> float:
        """The shortest of the three."""
        return min(self.first, self.between, self.after)


def _shown(value: float | NoReward | None) -> str:
    if isinstance(value, float):
        return rounded(value)
    return "no reward" if value is NO_REWARD else "open"


class _Server:
    """The loop of :meth:`Robot.serve`: one handler per event."""

    def __init__(
        self,
        robot: Robot,
        listener: Listener,
        silence: SilenceTimeouts | float,
        poll: float,
        stop: threading.Event | None,
        on_event: Callable[[str], None] | None,
    ) -> None:
        self.robot = robot
        self.listener = listener
        self.silence = SilenceTimeouts.of(silence)
        self.poll = _SECONDS("poll", poll)
        self.stop = stop
        self.say = on_event or (lambda line: None)
        self.served = 0
        self.last_word = time.monotonic()
        self.phase = "first"
        self.closer = robot.closure or ConversationClosure()
        self.handlers: dict[type, Callable[[Any], bool]] = {
            EndOfInput: lambda event: False,
            Departure: self.on_departure,
            Arrival: self.on_arrival,
            Utterance: self.on_utterance,
            Rating: self.on_rating,
            Vote: self.on_vote,
        }

    def run(self) -> int:
        robot = self.robot
        interrupted = False
        try:
            while self.stop is None or not self.stop.is_set():
                try:
                    event = self.listener.listen(min(self.poll, self.silence.shortest()))
                except InvalidArgumentError as exc:
                    logger.warning("input: %s", exc)
                    self.say(f"! {exc}")
                    continue
                robot.sweep()
                if event is None:
                    self.on_silence()
                    continue
                if not self.handlers[type(event)](event):
                    break
        except BaseException:
            interrupted = True
            raise
        finally:
            current = robot.current
            if current is not None:
                self.finish(current, interrupted=interrupted)
        return self.served

    # -- helpers ------------------------------------------------------------------

    def heard(self, phase: str) -> None:
        self.last_word = time.monotonic()
        self.phase = phase

    def open(self, context: Mapping[str, Any]) -> Encounter:
        encounter = self.robot.begin(context)
        self.served += 1
        self.heard("first")
        if encounter.decided:
            self.say(f"= encounter {encounter.decision_id}: arm {encounter.arm.name}")
        self.say(f"robot: {encounter.greet()}")
        return encounter

    def finish(self, encounter: Encounter, *, interrupted: bool = False) -> None:
        rewards = encounter.close(interrupted=interrupted)
        shown = ", ".join(f"{k}={rounded(v)}" for k, v in rewards.items()) or "none"
        if encounter.interrupted:
            learner = self.robot.learner
            decision = learner.decision(encounter.decision_id)
            later = (
                f"{learner.learn_from} closed as missing data (it cannot come now)"
                if decision.expired
                else ""
                if learner.learn_from in decision.rewards
                else "'/rate N' after the restart still rates it"
            )
            self.say(
                f"= encounter {encounter.decision_id} interrupted: {shown} "
                f"(no failure from a cut talk){'; ' + later if later else ''}"
            )
            return
        self.say(f"= encounter {encounter.decision_id} closed: {shown}")

    # -- one handler per event ----------------------------------------------------

    def on_silence(self) -> None:
        current = self.robot.current
        limit = getattr(self.silence, self.phase)
        if current is None or time.monotonic() - self.last_word < limit:
            return
        if self.rewarded_elsewhere(current):
            self.heard("after")  # a rating through another writer (a tablet server) is activity
            return
        self.say(f"= silence ({self.phase}): encounter {current.decision_id} ends")
        self.finish(current)

    def rewarded_elsewhere(self, encounter: Encounter) -> bool:
        """Whether another writer of the learner stored a reward for the open encounter."""
        if not encounter.decided:
            return False
        stored = self.robot.learner.decision(encounter.decision_id).rewards
        new = {s: r.value for s, r in stored.items() if s not in encounter.rewards}
        if new:
            encounter.stored(new)
        return bool(new)

    def on_departure(self, event: Departure) -> bool:
        current = self.robot.current
        if current is not None:
            self.finish(current)
        return True

    def on_arrival(self, event: Arrival) -> bool:
        current = self.robot.current
        if current is not None:
            self.finish(current)
        self.open(event.context)
        return True

    def on_utterance(self, event: Utterance) -> bool:
        current = self.robot.current
        if current is None:
            current = self.open({})
        undecided = not current.decided
        reply = current.hear(event.text)
        if undecided and current.decided:
            self.say(f"= encounter {current.decision_id}: arm {current.arm.name}")
        self.say(f"robot: {reply}")
        self.heard("after" if self.closer.closes(event.text) else "between")
        return True

    def on_rating(self, event: Rating) -> bool:
        robot = self.robot
        target = robot.current if robot.current is not None else robot.last
        if target is None and robot.previous_decision_id is not None:
            return self.rate_previous(robot.previous_decision_id, event)
        if target is None or not target.decided:
            self.say("! no encounter to rate")
            return True
        try:
            value = robot.rate(target.decision_id, event.value, source="listener")
        except InvalidArgumentError as exc:
            self.say(f"! {exc}")
            return True
        self.say(f"= rated {target.decision_id}: R_u={rounded(value)}")
        if target is robot.current:
            self.heard("after")  # rating on the tablet keeps the encounter open
        return True

    def rate_previous(self, decision_id: str, event: Rating) -> bool:
        """A rating before this run's first encounter: the store's last decision (a restart)."""
        try:
            value = self.robot.rate(decision_id, event.value, source="listener")
        except InvalidArgumentError as exc:
            self.say(f"! the last encounter before this run, {decision_id}, takes no rating: {exc}")
            return True
        shown = rounded(value)
        self.say(f"= rated {decision_id} (the last encounter before this run): R_u={shown}")
        return True

    def on_vote(self, event: Vote) -> bool:
        last = self.robot.last
        if last is None:
            self.say("! no encounter to vote on")
            return True
        try:
            outcome = self.robot.vote(
                last.decision_id, event.voter, event.success, signal=event.signal
            )
        except InvalidArgumentError as exc:
            self.say(f"! {exc}")
            return True
        if outcome.decided:
            self.say(f"= observers decided {last.decision_id}: {_shown(outcome.reward)}")
        else:
            self.say(f"= vote by {event.voter} on {last.decision_id} counted")
        return True
