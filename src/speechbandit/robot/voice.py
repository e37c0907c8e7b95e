"""How the robot's words reach the visitor: the :class:`Voice` protocol and its implementations.

The loop hands every robot turn to a voice as a :class:`RobotTurn`: the
text, the encounter's arm, the arm's rate level and verbosity, and the
speaking-rate multiplier the rate level maps to (the study's 0.80/1.20/1.60
by default). A robot with its own speech stack plugs in here, with one
small class or a plain function::

    def voice(turn):            # prints instead of speaking
        print(f"robot ({turn.rate}): {turn.text}")

    robot = Robot(learner, responder=TemplateResponder(), voice=voice)

Two voices ship: :class:`SynthesizerVoice` (a text-to-speech engine such as
espeak-ng or Google TTS, and an :class:`~speechbandit.robot.AudioSink`) and
:class:`SotaVoice` (the Sota's gestures from the words, its eyes, and an
inner voice for the sound). A voice's failures (the TTS down, the robot
unplugged) are reported in :attr:`Speech.problems` or raised; either way the
encounter goes on and notes them.

Examples
--------
>>> from speechbandit import SpeechArm
>>> turn = RobotTurn("Hello!", SpeechArm("slow", "concise"), speaking_rate=0.8,
...                  decision_id="d-1", index=0)
>>> turn.rate, turn.verbosity, turn.name, turn.language
('slow', 'concise', 'd-1-00', 'en')
>>> spoken = []
>>> as_voice(lambda t: spoken.append(t.text)).speak(turn) is None, spoken
(True, ['Hello!'])
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import attrs

from ..arms import Arm
from ..checks import number
from ..errors import InvalidArgumentError

if TYPE_CHECKING:
    from ..adapters.speech import Synthesizer
    from ..protocols import Driver
    from .audio import AudioSink

__all__ = [
    "EncounterAware",
    "RobotTurn",
    "SotaVoice",
    "Speech",
    "SynthesizerVoice",
    "Voice",
    "as_voice",
]


@attrs.frozen
class RobotTurn:
    """One robot turn to be spoken: the text and the style it is spoken in."""

    text: str
    #: The encounter's arm (its ``name``, ``rate`` and ``verbosity``).
    arm: Arm
    #: The TTS multiplier of the arm's rate level (None: the arm has no rate level).
    speaking_rate: float | None
    #: The encounter's decision id ("" before the style is chosen).
    decision_id: str
    #: The turn's position in the encounter's turn log.
    index: int
    #: The encounter's own id, known before the decision (the visitor approached):
    #: it names the turns spoken before the speech style is chosen.
    encounter_id: str = ""
    #: The language of ``text`` (``"en"``, ``"ja"``): the persona's for its greeting and
    #: farewell, the reply's for an answer (a Japanese visitor is answered in Japanese).
    language: str = "en"

    @property
    def rate(self) -> str | None:
        """The arm's rate level (``"slow"``, ``"normal"``, ``"fast"``), if it has one."""
        value = getattr(self.arm, "rate", None)
        return value if isinstance(value, str) else None

    @property
    def verbosity(self) -> str | None:
        """The arm's verbosity (``"concise"``, ``"detailed"``), if it has one."""
        value = getattr(self.arm, "verbosity", None)
        return value if isinstance(value, str) else None

    @property
    def name(self) -> str:
        """A name unique to this turn, usable as a file name.

        ``<decision id>-<index>`` once the style is chosen; before it (a
        greeting while a context source is still to be asked)
        ``<encounter id>-<index>``, so no two spoken turns share a name.
        """
        return f"{self.decision_id or self.encounter_id or 'turn'}-{self.index:02d}"


@attrs.frozen
class Speech:
    """What a voice reports about one turn it spoke (every field optional)."""

    #: How long the speech lasts, in seconds.
    seconds: float | None = None
    #: The audio file written, if any.
    audio: Path | None = None
    #: The gestures the robot accepted.
    gestures: tuple[str, ...] = ()
    #: Parts that failed, as ``"<part>: <error>"`` lines; the turn went on without them.
    problems: tuple[str, ...] = ()


@runtime_checkable
class Voice(Protocol):
    """Speaks each robot turn; returns what it can say about it, or None."""

    def speak(self, turn: RobotTurn) -> Speech | None:
        """Say ``turn.text`` in the turn's style (blocking until said, or not)."""
        ...


@runtime_checkable
class EncounterAware(Protocol):
    """A voice that also wants to know when an encounter starts and ends (eyes, lights)."""

    def encounter_started(self, decision_id: str) -> tuple[str, ...]:
        """A visitor is being served; returns the problems met, as ``"<part>: <error>"``."""
        ...

    def encounter_ended(self, decision_id: str) -> tuple[str, ...]:
        """The encounter closed; returns the problems met."""
        ...


def _problem(part: str, error: BaseException) -> str:
    return f"{part}: {type(error).__name__}: {error}"


class _FunctionVoice:
    def __init__(self, function: Callable[[RobotTurn], object]) -> None:
        self.function = function

    def __repr__(self) -> str:
        return f"as_voice({getattr(self.function, '__name__', self.function)!r})"

    def speak(self, turn: RobotTurn) -> Speech | None:
        result = self.function(turn)
        return result if isinstance(result, Speech) else None


def as_voice(voice: Voice | Callable[[RobotTurn], object]) -> Voice:
    """``voice`` itself if it has ``speak``; a function of a :class:`RobotTurn` wrapped as one."""
    if isinstance(voice, Voice):
        return voice
    if callable(voice):
        return _FunctionVoice(voice)
    raise InvalidArgumentError(
        f"'voice' must have speak(turn) or be a function of a RobotTurn, got {voice!r}"
    )


class SynthesizerVoice:
    """A text-to-speech engine at the arm's speaking rate, its audio sent to a sink.

    Parameters
    ----------
    synthesizer : Synthesizer
        ``EspeakTTS``, ``GoogleTTS`` or anything with ``synthesize(text, *, speaking_rate)``.
    audio : AudioSink, optional
        Where the speech goes (:class:`~speechbandit.robot.WavDirectory`,
        :class:`~speechbandit.robot.CommandPlayer`); None: synthesized and dropped.
    """

    def __init__(self, synthesizer: Synthesizer, audio: AudioSink | None = None) -> None:
        if not callable(getattr(synthesizer, "synthesize", None)):
            raise InvalidArgumentError(f"'synthesizer' must have synthesize(), got {synthesizer!r}")
        if audio is not None and not callable(getattr(audio, "play", None)):
            raise InvalidArgumentError(f"'audio' must have play(), got {audio!r}")
        self.synthesizer = synthesizer
        self.audio = audio

    def __repr__(self) -> str:
        return f"SynthesizerVoice({self.synthesizer!r}, {self.audio!r})"

    def speak(self, turn: RobotTurn) -> Speech:
        """Synthesize at ``turn.speaking_rate`` and play; failures become problems."""
        try:
            rate = 1.0 if turn.speaking_rate is None else turn.speaking_rate
            audio = self.synthesizer.synthesize(turn.text, speaking_rate=rate)
        except Exception as exc:  # the TTS down: the turn goes on without sound
            return Speech(problems=(_problem("synthesizer", exc),))
        path: Path | None = None
        problems: tuple[str, ...] = ()
        if self.audio is not None:
            try:
                path = self.audio.play(audio, name=turn.name)
            except Exception as exc:
                problems = (_problem("audio", exc),)
        return Speech(seconds=float(audio.duration), audio=path, problems=problems)


class SotaVoice:
    """The Sota robot: gestures from the words, its eyes per encounter, and an inner voice.

    Each turn first resets the robot's pose and queues the gestures its
    words call for (at most ``gesture_limit``), then lets ``inner`` speak, so
    the robot moves while it talks. Once the robot fails in an encounter it
    is left alone until the next one (the driver's backoff decides when to
    try it again).

    Parameters
    ----------
    driver : Driver
        The robot's body (:class:`~speechbandit.protocols.Driver`: the Sota's serial
        driver, or any driver of your own). The turn's pose turns the head to the
        visitor on the axes the driver declares (``HEAD_Y``, ``HEAD_P``).
    inner : Voice or function, optional
        The sound (a :class:`SynthesizerVoice`); None: gestures only.
    gesture_limit : int
        The most gestures per robot turn.
    """

    def __init__(
        self,
        driver: Driver,
        inner: Voice | Callable[[RobotTurn], object] | None = None,
        *,
        gesture_limit: int = 3,
    ) -> None:
        from ..protocols import Driver

        if not isinstance(driver, Driver):
            raise InvalidArgumentError(
                f"'driver' must be a Driver (axes, pose, leds, say_gestures, close), got {driver!r}"
            )
        self.driver = driver
        # Face the visitor, on the head axes the driver has (the Sota's: ahead, a little down).
        self._facing = {a: v for a, v in (("HEAD_Y", 0), ("HEAD_P", -5)) if a in driver.axes}
        self.inner = None if inner is None else as_voice(inner)
        self.gesture_limit = int(number(integer=True, low=1)("gesture_limit", gesture_limit))
        self._failed = False
        self._lock = threading.Lock()

    def __repr__(self) -> str:
        return f"SotaVoice({self.driver!r}, {self.inner!r})"

    def _device(self, what: str, action: Callable[[Driver], Any], problems: list[str]) -> Any:
        with self._lock:
            if self._failed:
                return None
        try:
            return action(self.driver)
        except Exception as exc:  # unplugged, busy or buggy: go on without the body
            problems.append(_problem(f"robot {what}", exc))
            with self._lock:
                self._failed = True
        return None

    def encounter_started(self, decision_id: str) -> tuple[str, ...]:
        """Blue eyes: a visitor is being served."""
        with self._lock:
            self._failed = False
        problems: list[str] = []
        self._device("eyes", lambda d: d.leds((0, 160, 255)), problems)
        return tuple(problems)

    def encounter_ended(self, decision_id: str) -> tuple[str, ...]:
        """Grey eyes: waiting for the next visitor."""
        problems: list[str] = []
        self._device("eyes", lambda d: d.leds((40, 40, 40)), problems)
        return tuple(problems)

    def speak(self, turn: RobotTurn) -> Speech:
        """Pose, gestures from the words, then the inner voice's sound."""
        problems: list[str] = []
        # A pose interrupts the robot's motion queue: each turn starts its own gestures, which
        # the robot plays while the speech (below, blocking for a player) is heard.
        self._device("pose", lambda d: d.pose(duration_ms=300, **self._facing), problems)
        played = self._device(
            "gestures", lambda d: d.say_gestures(turn.text, limit=self.gesture_limit), problems
        )
        sound = Speech()
        if self.inner is not None:
            try:
                sound = self.inner.speak(turn) or Speech()
            except Exception as exc:
                problems.append(_problem("voice", exc))
        return attrs.evolve(
            sound, gestures=tuple(played or ()), problems=(*problems, *sound.problems)
        )
