"""The kit's seam checks: check_driver for any driver, check_voice, check_listener,
check_context_source; each passes what speechbandit ships and catches a broken twin."""

from __future__ import annotations

import io
from collections.abc import Mapping
from typing import Any

import pytest

from speechbandit import AdapterError, AskDirectionDetector, InvalidArgumentError
from speechbandit.closable import Closable
from speechbandit.context import PAPER_CONTEXT
from speechbandit.errors import ClosedError
from speechbandit.protocols import Driver
from speechbandit.robot.listener import EndOfInput, LineListener, Utterance
from speechbandit.robot.voice import RobotTurn, Speech, as_voice
from speechbandit.testing import (
    CONTEXT_SOURCE_LAWS,
    LISTENER_LAWS,
    VOICE_LAWS,
    check_context_source,
    check_driver,
    check_listener,
    check_voice,
)

# -- a driver for another robot: two axes, no head --------------------------------


class ArmBot(Closable):
    """An in-memory robot arm: its own axes and ranges, nothing of the Sota's."""

    axes: Mapping[str, tuple[float, float]] = {"WRIST": (0.0, 90.0), "ELBOW": (-45.0, 45.0)}

    def __init__(self) -> None:
        self.sent: list[tuple[str, object]] = []
        self.lost = False
        self.closed = False

    def _send(self, what: str, value: object) -> bool:
        if self.closed:
            raise ClosedError("the arm is closed")
        if self.lost:
            raise AdapterError("the arm does not answer")
        self.sent.append((what, value))
        return True

    def pose(self, *, duration_ms: int, **angles: float) -> bool:
        if not isinstance(duration_ms, int) or duration_ms < 0:
            raise InvalidArgumentError(f"duration_ms must be >= 0, got {duration_ms!r}")
        for axis, angle in angles.items():
            if axis not in self.axes:
                raise InvalidArgumentError(f"unknown axis {axis!r}")
            low, high = self.axes[axis]
            if not low <= angle <= high:
                raise InvalidArgumentError(f"{axis}={angle} is outside [{low}, {high}]")
        return self._send("pose", angles)

    def leds(self, color: tuple[int, int, int]) -> bool:
        if len(color) != 3 or not all(0 <= c <= 255 for c in color):
            raise InvalidArgumentError(f"bad colour {color!r}")
        return self._send("leds", color)

    def say_gestures(self, text: str, *, limit: int = 3) -> list[str]:
        if not isinstance(text, str):
            raise InvalidArgumentError(f"text must be a str, got {text!r}")
        self._send("gestures", text)
        return ["wave"][:limit]

    def close(self) -> None:
        self.closed = True


def test_a_driver_of_another_robot_passes_check_driver() -> None:
    """check_driver takes the axes the driver declares: no Sota axis is assumed."""
    assert isinstance(ArmBot(), Driver)

    def disconnect(bot: Any) -> None:
        bot.lost = True

    report = check_driver(ArmBot, disconnect=disconnect)
    assert report.ok and not any(r.outcome == "skipped" for r in report.results), report


def test_a_driver_that_trusts_any_angle_fails() -> None:
    """A pose outside the declared range must be refused before anything is sent."""

    class Trusting(ArmBot):
        def pose(self, *, duration_ms: int, **angles: float) -> bool:
            return self._send("pose", angles)

    report = check_driver(Trusting, raise_on_failure=False)
    assert report["bad commands are refused before anything is sent"].outcome == "failed"


def test_a_driver_without_declared_axes_fails() -> None:
    """The Driver protocol asks for axes; a driver with none is not one."""

    class Headless(ArmBot):
        axes: Mapping[str, tuple[float, float]] = {}

    report = check_driver(Headless, raise_on_failure=False)
    assert report["is a driver"].outcome == "failed"


# -- voices ----------------------------------------------------------------------


class Recorder:
    """A voice that writes nothing and reports each turn; it has eyes and closes."""

    def __init__(self) -> None:
        self.turns: list[RobotTurn] = []

    def speak(self, turn: RobotTurn) -> Speech:
        self.turns.append(turn)
        return Speech(seconds=len(turn.text) / 15.0)

    def encounter_started(self, decision_id: str) -> tuple[str, ...]:
        return ()

    def encounter_ended(self, decision_id: str) -> tuple[str, ...]:
        return ()

    def close(self) -> None:
        pass


def test_voices_pass_check_voice(sota_emulator: Any) -> None:
    """A function voice, a voice of one's own and the Sota's body (on the emulator) pass."""
    assert check_voice(lambda: as_voice(lambda turn: None)).ok
    assert all(r.outcome == "passed" for r in check_voice(Recorder).results)
    pytest.importorskip("serial")
    from speechbandit.adapters.sota import SotaDriver
    from speechbandit.robot.voice import SotaVoice

    drivers: list[Any] = []

    def sota() -> Any:  # one robot at a time: the port is locked while a driver holds it
        for driver in drivers:
            driver.close()
        sota_emulator.reopen()
        drivers.append(SotaDriver.open(sota_emulator.port, timeout=0.05, retries=1))
        return SotaVoice(drivers[-1], Recorder())

    try:
        report = check_voice(sota)
    finally:
        for driver in drivers:
            driver.close()
    assert report["speaks every arm's turn"].outcome == "passed", report
    assert report["encounter hooks report problems as text"].outcome == "passed", report


def test_a_voice_that_returns_text_fails() -> None:
    """speak must return a Speech or None."""

    class Chatty(Recorder):
        def speak(self, turn: RobotTurn) -> Any:
            return turn.text

    report = check_voice(Chatty, raise_on_failure=False)
    assert report["speaks every arm's turn"].outcome == "failed"


def test_a_voice_whose_hooks_return_none_fails() -> None:
    """An encounter hook reports its problems as a tuple of lines, never None."""

    class Mute(Recorder):
        def encounter_ended(self, decision_id: str) -> Any:
            return None

    report = check_voice(Mute, raise_on_failure=False)
    assert report["encounter hooks report problems as text"].outcome == "failed"
    assert report.laws == VOICE_LAWS


# -- listeners -------------------------------------------------------------------

SCRIPT = b"/visitor crowd=yes group=single\nWhere is the cafe?\n\n/rate 6\n"


def test_the_line_listener_passes_check_listener() -> None:
    """LineListener over a script: events, a final end of input, close."""
    report = check_listener(lambda: LineListener(io.BytesIO(SCRIPT)))
    assert report.ok and report.laws == LISTENER_LAWS


class Ghost:
    """A listener that hears voices after its input ended, and after close."""

    def __init__(self) -> None:
        self.ended = False

    def listen(self, timeout: float | None) -> Any:
        if not self.ended:
            self.ended = True
            return EndOfInput()
        return Utterance("boo")

    def close(self) -> None:
        pass


def test_a_listener_that_speaks_after_the_end_fails() -> None:
    """After EndOfInput (or close) there is nothing more to hear."""
    report = check_listener(Ghost, raise_on_failure=False)
    assert report["the end of input is final"].outcome == "failed"
    assert report["close is idempotent and ends the input"].outcome == "failed"


def test_a_listener_of_odd_events_fails() -> None:
    """A dict is not an event."""

    class Raw(Ghost):
        def listen(self, timeout: float | None) -> Any:
            return {"text": "hello"}

    report = check_listener(Raw, max_events=5, raise_on_failure=False)
    assert report["every event is an Event until the input ends"].outcome == "failed"


# -- context sources -------------------------------------------------------------


def test_the_shipped_context_sources_pass() -> None:
    """The ask-direction detector, the operator's page and their merge pass, with the spec."""
    from speechbandit.console.context import OperatorContext
    from speechbandit.robot.config import MergedContext

    assert check_context_source(AskDirectionDetector, spec=PAPER_CONTEXT).ok

    def operator() -> Any:
        source = OperatorContext()
        source.set(crowd="yes")
        return source

    assert check_context_source(operator, spec=PAPER_CONTEXT).ok
    merged = check_context_source(
        lambda: MergedContext([operator(), AskDirectionDetector()]), spec=PAPER_CONTEXT
    )
    assert merged.ok and merged.laws == CONTEXT_SOURCE_LAWS


class Leaky:
    """Hands out its own dict: the caller can change what it will answer next."""

    def __init__(self) -> None:
        self.known: dict[str, object] = {"crowd": "yes"}

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        return self.known


def test_a_source_that_hands_out_its_state_fails() -> None:
    """Changing the answer must not change the source."""
    report = check_context_source(Leaky, raise_on_failure=False)
    assert report["answers are the source's, not the caller's"].outcome == "failed"


def test_a_source_of_unknown_levels_fails_with_a_spec() -> None:
    """With the spec, every answer must name its variables' levels."""

    class Vague(Leaky):
        def context(self, utterance: str | None = None) -> Mapping[str, object]:
            return {"crowd": "maybe"}

    report = check_context_source(Vague, spec=PAPER_CONTEXT, raise_on_failure=False)
    assert report["answers with a mapping of the spec's variables"].outcome == "failed"
    assert check_context_source(Vague, raise_on_failure=False).ok  # no spec: any level
