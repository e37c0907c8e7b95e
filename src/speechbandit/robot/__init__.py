"""The robot: encounters, its voice and persona, its input, audio output and configuration.

:class:`Robot` (:mod:`speechbandit.robot.robot`) serves visitors one
:class:`Encounter` (:mod:`speechbandit.robot.encounter`) at a time; a
:class:`Voice` (:mod:`speechbandit.robot.voice`) says its words and a
:class:`Persona` (:mod:`speechbandit.robot.persona`) says who it is; a
:class:`~speechbandit.robot.listener.Listener` brings the visitors' words;
:func:`~speechbandit.robot.config.load_config` builds everything from a
``robot.toml`` (``speechbandit run``); and :mod:`speechbandit.demo`
runs the whole field study offline (``speechbandit demo``).
"""

from __future__ import annotations

from ..context import ContextSource
from ..errors import ConfigError, _renamed
from .audio import AudioSink, CommandPlayer, WavDirectory
from .encounter import Encounter, EncounterStatus, TurnRecord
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
from .persona import NEUTRAL_PERSONA, SOTA_PERSONA, Persona
from .robot import (
    DEFAULT_FALLBACK,
    DEFAULT_GREETINGS,
    RecordedReward,
    Robot,
    RobotStatus,
    SilenceTimeouts,
    VoteOutcome,
)
from .voice import EncounterAware, RobotTurn, SotaVoice, Speech, SynthesizerVoice, Voice, as_voice

__all__ = [
    "DEFAULT_FALLBACK",
    "DEFAULT_GREETINGS",
    "NEUTRAL_PERSONA",
    "SOTA_PERSONA",
    "Arrival",
    "AudioSink",
    "CommandPlayer",
    "ConfigError",
    "ContextSource",
    "Departure",
    "Encounter",
    "EncounterAware",
    "EncounterStatus",
    "EndOfInput",
    "Event",
    "LineListener",
    "Listener",
    "Persona",
    "Rating",
    "RecordedReward",
    "Robot",
    "RobotStatus",
    "RobotTurn",
    "SilenceTimeouts",
    "SotaVoice",
    "Speech",
    "SynthesizerVoice",
    "TurnRecord",
    "Utterance",
    "Voice",
    "Vote",
    "VoteOutcome",
    "WavDirectory",
    "as_voice",
]

__getattr__ = _renamed(
    __name__,
    "AudioPlaybackError",
    "EncounterClosedError",
    "RobotBusyError",
    "RobotClosedError",
    "UndecidedError",
)
