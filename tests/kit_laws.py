"""The listener and context-source laws, from the testing kit once it has them.

``speechbandit.testing`` is getting ``check_listener`` and
``check_context_source`` (issue 23, part A). Until they are there, the same
laws are checked here; once they are, these helpers call the kit's, so the
perception and speech tests adopt them without change.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from speechbandit.context import ContextSource
from speechbandit.robot.listener import (
    Arrival,
    Departure,
    EndOfInput,
    Listener,
    Rating,
    Utterance,
    Vote,
)

_EVENTS = (Arrival, Utterance, Departure, Rating, Vote, EndOfInput)


def _kit(name: str) -> Callable[..., Any] | None:
    try:
        import speechbandit.testing as kit

        found = getattr(kit, name)
    except (ImportError, AttributeError):
        return None
    return found if callable(found) else None


def check_listener(make: Callable[[], Any], *, limit: int = 10_000) -> list[Any]:
    """The listener laws on ``make()``; returns the events it gave before its end of input."""
    kit = _kit("check_listener")
    if kit is not None:
        kit(make)
    listener = make()
    assert isinstance(listener, Listener), f"{listener!r} has no listen(timeout) or close()"
    events: list[Any] = []
    try:
        for _ in range(limit):
            event = listener.listen(0.5)
            assert event is None or isinstance(event, _EVENTS), f"listen gave {event!r}"
            if isinstance(event, EndOfInput):
                break
            if event is not None:
                events.append(event)
        else:
            raise AssertionError(f"no EndOfInput within {limit} calls")
        assert isinstance(listener.listen(0.0), EndOfInput), "the end of input did not last"
    finally:
        listener.close()
    listener.close()  # idempotent
    assert isinstance(listener.listen(0.0), EndOfInput), "a closed listener must end its input"
    return events


def check_context_source(source: Any, utterances: tuple[str | None, ...] = (None, "Hello")) -> None:
    """The context-source laws: a ContextSource answering a mapping of names to levels."""
    kit = _kit("check_context_source")
    if kit is not None:
        kit(lambda: source)
    assert isinstance(source, ContextSource), f"{source!r} has no context(utterance=None)"
    for utterance in utterances:
        found = source.context(utterance)
        assert isinstance(found, dict), f"context({utterance!r}) gave {found!r}"
        for key, value in found.items():
            assert isinstance(key, str) and isinstance(value, (str, int, float)), (key, value)
