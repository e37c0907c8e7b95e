"""Laws for the robot loop's seams: ``check_voice``, ``check_listener``, ``check_context_source``.

The :class:`~speechbandit.robot.Robot` speaks through a
:class:`~speechbandit.robot.voice.Voice`, hears through a
:class:`~speechbandit.robot.listener.Listener` and asks a
:class:`~speechbandit.ContextSource` about the visitor; these checks hold your
own implementation of each to what the loop relies on.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Mapping, MutableMapping, Sequence
from typing import Any

from ..arms import SPEECH_ARMS, Arm
from ..context import ContextSource, ContextSpec
from .adapters import _finish
from .report import ConformanceReport, Skip, run_law

__all__ = [
    "CONTEXT_SOURCE_LAWS",
    "LISTENER_LAWS",
    "VOICE_LAWS",
    "check_context_source",
    "check_listener",
    "check_voice",
]

_TEXT = "The bookshop is on the second floor, next to the cafe."


def _problems(value: object, what: str) -> None:
    assert isinstance(value, tuple) and all(isinstance(p, str) for p in value), (
        f"{what} must return a tuple of problem lines (str), got {value!r}"
    )


def _closes(subject: object) -> None:
    close = getattr(subject, "close", None)
    if not callable(close):
        raise Skip("it has no close()")
    close()
    close()  # a second close is harmless


# -- voices --------------------------------------------------------------------

VOICE_LAWS: tuple[str, ...] = (
    "is a voice",
    "speaks every arm's turn",
    "encounter hooks report problems as text",
    "close is idempotent",
)


def check_voice(
    make: Callable[[], Any],
    *,
    arms: Sequence[Arm] = SPEECH_ARMS,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the voices ``make()`` builds (each law builds its own).

    The loop calls ``speak(turn)`` once per robot turn, with the encounter's
    arm (its rate and verbosity), and reads the :class:`~speechbandit.robot.voice.Speech`
    it returns (or None); a voice that is also
    :class:`~speechbandit.robot.voice.EncounterAware` hears when each encounter
    starts and ends, and reports the parts that failed as text rather than
    raising (the loop goes on without them).

    Parameters
    ----------
    make
        Builds a fresh voice.
    arms
        The arms whose turns it must speak (the six speech styles by default).
    """
    from ..robot.voice import EncounterAware, RobotTurn, Speech, Voice

    def kind() -> None:
        voice = make()
        assert isinstance(voice, Voice), f"{type(voice).__name__} has no speak(turn)"

    def speaks() -> None:
        voice = make()
        for i, arm in enumerate(arms):
            rate = {"slow": 0.8, "normal": 1.0, "fast": 1.25}.get(getattr(arm, "rate", ""), None)
            turn = RobotTurn(_TEXT, arm, rate, f"decision-{i}", i)
            said = voice.speak(turn)
            assert said is None or isinstance(said, Speech), (
                f"speak({arm.name} turn) returned {said!r}, not a Speech or None"
            )
            if said is None:
                continue
            seconds = said.seconds
            assert seconds is None or (
                isinstance(seconds, numbers.Real) and math.isfinite(seconds) and seconds >= 0
            ), f"{arm.name}: Speech.seconds must be None or >= 0 seconds, got {seconds!r}"
            assert isinstance(said.gestures, tuple) and all(
                isinstance(g, str) for g in said.gestures
            ), f"{arm.name}: Speech.gestures must be a tuple of names, got {said.gestures!r}"
            _problems(said.problems, f"{arm.name}: Speech.problems")

    def hooks() -> None:
        voice = make()
        aware = voice if isinstance(voice, EncounterAware) else None
        if aware is None:
            raise Skip("not EncounterAware (no encounter_started, encounter_ended)")
        _problems(aware.encounter_started("decision-0"), "encounter_started")
        voice.speak(RobotTurn(_TEXT, arms[0], None, "decision-0", 0))
        _problems(aware.encounter_ended("decision-0"), "encounter_ended")

    def closes() -> None:
        _closes(make())

    laws = [kind, speaks, hooks, closes]
    results = [run_law(n, law) for n, law in zip(VOICE_LAWS, laws, strict=True)]
    return _finish(type(make()).__name__, results, raise_on_failure)


# -- listeners -----------------------------------------------------------------

LISTENER_LAWS: tuple[str, ...] = (
    "is a listener",
    "every event is an Event until the input ends",
    "the end of input is final",
    "close is idempotent and ends the input",
)


def check_listener(
    make: Callable[[], Any],
    *,
    timeout: float = 0.05,
    max_events: int = 1000,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the listeners ``make()`` builds: each over an input that ends (a script, a file).

    The loop calls ``listen(timeout)`` again and again: each answer is None
    (nothing happened) or one event (:class:`~speechbandit.robot.listener.Arrival`,
    ``Utterance``, ``Departure``, ``Rating``, ``Vote``, ``EndOfInput``), and
    once the input has ended it stays ended; ``close()`` is harmless twice and
    ends the input.

    Parameters
    ----------
    make
        Builds a fresh listener over the same finite input.
    timeout
        What each ``listen`` is given.
    max_events
        The input must end within this many calls.
    """
    from ..robot.listener import (
        Arrival,
        Departure,
        EndOfInput,
        Listener,
        Rating,
        Utterance,
        Vote,
    )

    def kind() -> None:
        listener = make()
        assert isinstance(listener, Listener), (
            f"{type(listener).__name__} lacks listen(timeout) or close()"
        )

    def check(event: object) -> None:
        assert event is None or isinstance(
            event, (Arrival, Utterance, Departure, Rating, Vote, EndOfInput)
        ), f"listen returned {event!r}, not an event or None"
        if isinstance(event, Arrival):
            assert isinstance(event.context, Mapping) and all(
                isinstance(k, str) for k in event.context
            ), f"an Arrival's context must map variable names, got {event.context!r}"
        if isinstance(event, Utterance):
            assert isinstance(event.text, str), f"an Utterance's text must be a str: {event!r}"
        if isinstance(event, Rating):
            assert isinstance(event.value, int) and not isinstance(event.value, bool), (
                f"a Rating's value must be an int: {event!r}"
            )

    def until_end(listener: Any) -> None:
        for _ in range(max_events):
            event = listener.listen(timeout)
            check(event)
            if isinstance(event, EndOfInput):
                return
        raise AssertionError(f"no EndOfInput within {max_events} calls of listen({timeout})")

    def events() -> None:
        until_end(make())

    def final() -> None:
        listener = make()
        until_end(listener)
        for _ in range(3):
            again = listener.listen(timeout)
            assert isinstance(again, EndOfInput), (
                f"after EndOfInput, listen returned {again!r} (the input had ended)"
            )

    def closes() -> None:
        listener = make()
        listener.close()
        listener.close()
        for _ in range(3):
            after = listener.listen(timeout)
            assert isinstance(after, EndOfInput), f"after close, listen returned {after!r}"

    laws = [kind, events, final, closes]
    results = [run_law(n, law) for n, law in zip(LISTENER_LAWS, laws, strict=True)]
    return _finish(type(make()).__name__, results, raise_on_failure)


# -- context sources -----------------------------------------------------------

CONTEXT_SOURCE_LAWS: tuple[str, ...] = (
    "is a context source",
    "answers with a mapping of the spec's variables",
    "answers are the source's, not the caller's",
)


def check_context_source(
    make: Callable[[], Any],
    *,
    spec: ContextSpec | None = None,
    utterances: Iterable[str] = ("Where is the bookshop?", "Hello!", ""),
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the context sources ``make()`` builds.

    The loop asks ``context(None)`` when a visitor approaches and
    ``context(utterance)`` after the first utterance; the answer maps
    variable names to levels (of ``spec``, when given), asking again gives
    the same answer, and the caller changing the mapping it got changes
    nothing in the source.

    Parameters
    ----------
    make
        Builds a fresh context source.
    spec
        The context variables its answers must be levels of (None: any names).
    utterances
        First utterances to ask about.
    """
    said: list[str | None] = [None, *utterances]

    def kind() -> None:
        source = make()
        assert isinstance(source, ContextSource), f"{type(source).__name__} has no context()"

    def answers() -> None:
        source = make()
        for utterance in said:
            answer = source.context(utterance)
            assert isinstance(answer, Mapping) and all(isinstance(k, str) for k in answer), (
                f"context({utterance!r}) returned {answer!r}, not a mapping of variable names"
            )
            if spec is not None:
                spec.check(answer)  # a ContextError names the variable and level

    def owned() -> None:
        source = make()
        for utterance in said:
            first = source.context(utterance)
            kept = dict(first)
            assert dict(source.context(utterance)) == kept, (
                f"context({utterance!r}) answered twice differently"
            )
            if isinstance(first, MutableMapping):
                first.clear()
                first["__changed_by_the_caller__"] = "yes"
            assert dict(source.context(utterance)) == kept, (
                f"changing what context({utterance!r}) returned changed the source's answer"
            )

    laws = [kind, answers, owned]
    results = [run_law(n, law) for n, law in zip(CONTEXT_SOURCE_LAWS, laws, strict=True)]
    return _finish(type(make()).__name__, results, raise_on_failure)
