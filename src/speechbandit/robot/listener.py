"""Where visitors' words come from: the :class:`Listener` protocol and a line-based listener.

The loop (:meth:`speechbandit.robot.Robot.serve`) asks its listener for the
next event, waiting at most a few seconds at a time. An event is one of

- :class:`Arrival`: someone came near (what is known about them: crowd, group...);
- :class:`Utterance`: the visitor said something (one user turn);
- :class:`Departure`: the visitor left (the encounter ends);
- :class:`Rating`: the visitor's rating from the tablet, for the last encounter;
- :class:`Vote`: an observer's Success/Failure vote on the last encounter;
- :class:`EndOfInput`: no more visitors; the loop stops.

``listen`` returns ``None`` when nothing happened within its timeout; the
loop ends an encounter after ``silence_timeout`` seconds without a word.

A speech recogniser plugs in here: a class with ``listen(timeout)`` and
``close()`` that returns an :class:`Arrival` when the person detector fires,
an :class:`Utterance` for each recognised utterance and a :class:`Departure`
when the visitor walks away. :class:`LineListener` is the typed version:
one line per user turn (see docs/robot.md for the line format).

Examples
--------
>>> import io
>>> lines = b"/visitor crowd=yes group=single\\nWhere is the cafe?\\n\\n"
>>> listener = LineListener(io.BytesIO(lines))
>>> listener.listen(0.1), listener.listen(0.1), listener.listen(0.1), listener.listen(0.1)
(Arrival(context={'crowd': 'yes', 'group': 'single'}), Utterance(text='Where is the cafe?'), \
Departure(), EndOfInput())
"""

from __future__ import annotations

import io
import os
import select
from typing import Any, BinaryIO, Protocol, runtime_checkable

import attrs

from ..closable import Closable
from ..errors import InvalidArgumentError

__all__ = [
    "Arrival",
    "Departure",
    "EndOfInput",
    "Event",
    "LineListener",
    "Listener",
    "Rating",
    "Utterance",
    "Vote",
    "parse_line",
]


@attrs.frozen
class Arrival:
    """A visitor came near; ``context`` is what is known about the situation."""

    context: dict[str, Any] = attrs.field(factory=dict)


@attrs.frozen
class Utterance:
    """The visitor said ``text`` (one user turn)."""

    text: str


@attrs.frozen
class Departure:
    """The visitor left: the encounter ends."""


@attrs.frozen
class Rating:
    """The visitor's rating (1..7 in the study) for the last encounter."""

    value: int


@attrs.frozen
class Vote:
    """An observer's Success/Failure vote on the last encounter (``signal``: which one)."""

    voter: str
    success: bool
    signal: str | None = None


@attrs.frozen
class EndOfInput:
    """No more visitors: the loop stops."""


Event = Arrival | Utterance | Departure | Rating | Vote | EndOfInput


@runtime_checkable
class Listener(Protocol):
    """The source of visitors and their words (a speech recogniser, a keyboard, a script)."""

    def listen(self, timeout: float | None) -> Event | None:
        """The next event, waiting at most ``timeout`` seconds (None: nothing happened)."""
        ...

    def close(self) -> None:
        """Release the input; calling it twice is harmless."""
        ...


def _value(text: str) -> Any:
    lowered = text.lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        number = float(text)
    except ValueError:
        return text
    return number if number == number and abs(number) != float("inf") else text


def parse_line(line: str) -> Event:
    """One input line as an event.

    A blank line is a :class:`Departure`; ``/visitor key=value ...`` an
    :class:`Arrival` (values that look like numbers or true/false become
    them); ``/rate N`` a :class:`Rating`; ``/vote VOTER success|failure
    [SIGNAL]`` a :class:`Vote`; ``/bye`` a Departure; ``/quit``
    :class:`EndOfInput`; anything else an :class:`Utterance`.

    Examples
    --------
    >>> parse_line("/visitor crowd=no visitors=2")
    Arrival(context={'crowd': 'no', 'visitors': 2})
    >>> parse_line("/rate 6"), parse_line("   ")
    (Rating(value=6), Departure())
    """
    text = line.strip()
    if not text:
        return Departure()
    if not text.startswith("/"):
        return Utterance(text)
    command, _, rest = text.partition(" ")
    if command == "/visitor":
        context: dict[str, Any] = {}
        for pair in rest.split():
            key, equals, value = pair.partition("=")
            if not equals or not key:
                raise InvalidArgumentError(f"/visitor takes key=value pairs, got {pair!r}")
            context[key] = _value(value)
        return Arrival(context)
    if command == "/rate":
        try:
            return Rating(int(rest.strip()))
        except ValueError:
            raise InvalidArgumentError(
                f"/rate takes a whole number, got {rest.strip()!r}"
            ) from None
    if command == "/vote":
        parts = rest.split()
        if len(parts) not in (2, 3) or parts[1] not in ("success", "failure"):
            raise InvalidArgumentError(
                f"/vote takes VOTER success|failure [SIGNAL], got {rest.strip()!r}"
            )
        return Vote(parts[0], parts[1] == "success", parts[2] if len(parts) == 3 else None)
    if command == "/bye":
        return Departure()
    if command == "/quit":
        return EndOfInput()
    raise InvalidArgumentError(
        f"unknown command {command!r}; the commands are /visitor, /rate, /vote, /bye and /quit"
    )


class LineListener(Closable):
    """Events from lines of text (standard input by default), one line per user turn.

    Reading waits with ``select`` on the file descriptor when the stream has
    one (a pipe, a terminal), so a silent visitor times out; streams
    without one (``io.BytesIO``) are read directly. Lines are UTF-8; a line
    that is not a valid command raises :class:`InvalidArgumentError` (the
    loop logs it and reads on).

    Parameters
    ----------
    stream : binary file, optional
        Defaults to ``sys.stdin.buffer``.
    """

    def __init__(self, stream: BinaryIO | None = None) -> None:
        if stream is None:
            import sys

            stream = sys.stdin.buffer
        self._stream = stream
        try:
            self._fd: int | None = stream.fileno()
        except (OSError, io.UnsupportedOperation, AttributeError):
            self._fd = None
        self._buffer = b""
        self._eof = False
        self._closed = False

    def __repr__(self) -> str:
        return f"LineListener(fd={self._fd})"

    def _read_line(self, timeout: float | None) -> bytes | None:
        while b"\n" not in self._buffer and not self._eof:
            if self._fd is None:
                chunk = self._stream.readline()
            else:
                ready, _, _ = select.select([self._fd], [], [], timeout)
                if not ready:
                    return None
                chunk = os.read(self._fd, 65536)
            if not chunk:
                self._eof = True
            self._buffer += chunk
        if b"\n" in self._buffer:
            line, _, self._buffer = self._buffer.partition(b"\n")
            return line
        if self._buffer:
            line, self._buffer = self._buffer, b""
            return line
        return None

    def listen(self, timeout: float | None) -> Event | None:
        """The next line's event; None if no full line came within ``timeout`` seconds."""
        if self._closed:
            return EndOfInput()
        line = self._read_line(timeout)
        if line is None:
            return EndOfInput() if self._eof else None
        return parse_line(line.decode("utf-8", "replace"))

    def close(self) -> None:
        """Stop reading (the stream itself stays open: it is the caller's)."""
        self._closed = True
