"""The robot: the interaction loop, its input, its audio output and its configuration.

:class:`Robot` serves visitors one :class:`Encounter` at a time (see
:mod:`speechbandit.robot.loop`); a :class:`~speechbandit.robot.listener.Listener`
brings the visitors' words; :func:`~speechbandit.robot.config.load_config`
builds everything from a ``robot.toml`` (``speechbandit run``); and
:mod:`speechbandit.robot.demo` runs the whole field study offline
(``speechbandit demo``).
"""

from __future__ import annotations

from .audio import AudioPlaybackError, AudioSink, CommandPlayer, WavDirectory
from .listener import (
    Arrival,
    Departure,
    EndOfInput,
    Event,
    LineListener,
    Listener,
    Rating,
    Utterance,
    Vote,
)
from .loop import (
    DEFAULT_FALLBACK,
    DEFAULT_GREETINGS,
    Encounter,
    EncounterClosedError,
    EncounterStatus,
    Robot,
    RobotBusyError,
    RobotStatus,
    TurnRecord,
)

__all__ = [
    "DEFAULT_FALLBACK",
    "DEFAULT_GREETINGS",
    "Arrival",
    "AudioPlaybackError",
    "AudioSink",
    "CommandPlayer",
    "Departure",
    "Encounter",
    "EncounterClosedError",
    "EncounterStatus",
    "EndOfInput",
    "Event",
    "LineListener",
    "Listener",
    "Rating",
    "Robot",
    "RobotBusyError",
    "RobotStatus",
    "TurnRecord",
    "Utterance",
    "Vote",
    "WavDirectory",
]
