"""Speaking rate: the :class:`Synthesizer` interface, synthesized :class:`Audio`, and
the mapping from an arm's rate level to a TTS speaking-rate multiplier.

The field study drove Google Cloud TTS with the multipliers slow=0.80,
normal=1.20 and fast=1.60 (:class:`SpeakingRates` by default). Backends:
:mod:`speechbandit.adapters.espeak` (offline, espeak-ng) and
:mod:`speechbandit.adapters.google_tts` (extra ``google``).

Errors::

    AdapterError
    └── AdapterError                 a synthesizer failed
        ├── ClosedError     used after close()
        ├── UnavailableError   the engine (espeak-ng, sox) is not installed
        ├── UnavailableError  the service is down, unreachable or too slow
        ├── AuthError       no or bad credentials
        └── RequestRejectedError     the service refused the request (bad voice, ...)
    InvalidArgumentError
    ├── InvalidArgumentError       a multiplier outside [0.25, 2.0], or not a number
    ├── UnknownNameError               an arm's rate level has no multiplier
    └── InvalidDataError              bytes that are not a PCM WAV file

Examples
--------
>>> from speechbandit import SpeechArm
>>> from speechbandit.adapters.speech import SpeakingRates
>>> rates = SpeakingRates()
>>> rates.for_arm(SpeechArm("fast", "concise"))
1.6
>>> SpeakingRates({"slow": 0.9, "normal": 1.0, "fast": 1.25})["slow"]
0.9
"""

from __future__ import annotations

import io
import math
import wave
from collections.abc import Iterator, Mapping
from typing import Any, Final, Protocol, runtime_checkable

import attrs

from .._deprecated import renamed_names
from ..errors import InvalidArgumentError, InvalidDataError, UnknownNameError, _renamed

__all__ = [
    "MAX_SPEAKING_RATE",
    "MIN_SPEAKING_RATE",
    "STUDY_SPEAKING_RATES",
    "Audio",
    "SpeakingRates",
    "Synthesizer",
    "check_speaking_rate",
    "check_speech_text",
]

#: Google Cloud TTS's documented speaking-rate range (``AudioConfig.speaking_rate``).
MIN_SPEAKING_RATE: Final = 0.25
MAX_SPEAKING_RATE: Final = 2.0
#: The field study's multipliers (paper, Table 2).
STUDY_SPEAKING_RATES: Final[Mapping[str, float]] = {"slow": 0.80, "normal": 1.20, "fast": 1.60}


def check_speaking_rate(value: object) -> float:
    """``value`` as a float, or :class:`InvalidArgumentError` if outside [0.25, 2.0].

    Examples
    --------
    >>> check_speaking_rate(1)
    1.0
    >>> check_speaking_rate(3.0)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    speechbandit...InvalidArgumentError: speaking_rate must be in [0.25, 2.0], got 3.0
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidArgumentError(f"speaking_rate must be a number, got {value!r}")
    rate = float(value)
    if not math.isfinite(rate) or not MIN_SPEAKING_RATE <= rate <= MAX_SPEAKING_RATE:
        raise InvalidArgumentError(
            f"speaking_rate must be in [{MIN_SPEAKING_RATE}, {MAX_SPEAKING_RATE}], got {value!r}"
        )
    return rate


def check_speech_text(text: object) -> str:
    """``text`` if it is a string with something to say, else :class:`InvalidArgumentError`."""
    if not isinstance(text, str):
        raise InvalidArgumentError(f"text must be a string, got {type(text).__name__}")
    if not text.strip():
        raise InvalidArgumentError("text is empty: there is nothing to say")
    if "\x00" in text:
        raise InvalidArgumentError("text contains a NUL character")
    return text


@attrs.frozen
class Audio:
    """Synthesized speech: a WAV file, its sample rate and its duration.

    Parameters
    ----------
    wav : bytes
        A complete WAV file (RIFF header and PCM samples).
    sample_rate : int
        Samples per second, as in the WAV header.
    duration : float
        Length in seconds, from the WAV header.

    Examples
    --------
    >>> audio = Audio.from_pcm(b"\\x00\\x00" * 8000, sample_rate=16000)
    >>> audio.sample_rate, audio.duration
    (16000, 0.5)
    >>> Audio.from_wav(audio.wav) == audio
    True
    """

    wav: bytes = attrs.field(repr=lambda wav: f"<{len(wav)} bytes>")
    sample_rate: int = attrs.field()
    duration: float = attrs.field()

    def __attrs_post_init__(self) -> None:
        if not isinstance(self.wav, bytes) or self.wav[:4] != b"RIFF":
            raise InvalidDataError("wav must be the bytes of a WAV file (starting b'RIFF')")
        rate = self.sample_rate
        if isinstance(rate, bool) or not isinstance(rate, int) or rate <= 0:
            raise InvalidDataError(f"sample_rate must be a positive int, got {rate!r}")
        duration = self.duration
        if (
            isinstance(duration, bool)
            or not isinstance(duration, (int, float))
            or not math.isfinite(duration)
            or duration < 0
        ):
            raise InvalidDataError(f"duration must be a finite number >= 0, got {duration!r}")

    @classmethod
    def from_wav(cls, wav: bytes) -> Audio:
        """Read sample rate and duration from a WAV file's header."""
        if not isinstance(wav, (bytes, bytearray)):
            raise InvalidDataError(f"WAV data must be bytes, got {type(wav).__name__}")
        data = bytes(wav)
        try:
            with wave.open(io.BytesIO(data), "rb") as reader:
                rate, frames = reader.getframerate(), reader.getnframes()
        except (wave.Error, EOFError) as exc:
            raise InvalidDataError(f"not a PCM WAV file ({len(data)} bytes): {exc}") from exc
        if rate <= 0:
            raise InvalidDataError(f"WAV header gives a sample rate of {rate}")
        return cls(data, rate, frames / rate)

    @classmethod
    def from_pcm(cls, pcm: bytes, *, sample_rate: int, channels: int = 1) -> Audio:
        """Wrap raw 16-bit little-endian PCM samples in a WAV header."""
        if isinstance(sample_rate, bool) or not isinstance(sample_rate, int) or sample_rate <= 0:
            raise InvalidDataError(f"sample_rate must be a positive int, got {sample_rate!r}")
        if len(pcm) % (2 * channels):
            raise InvalidDataError(
                f"{len(pcm)} bytes is not a whole number of 16-bit frames of {channels} channel(s)"
            )
        buffer = io.BytesIO()
        with wave.open(buffer, "wb") as writer:
            writer.setnchannels(channels)
            writer.setsampwidth(2)
            writer.setframerate(sample_rate)
            writer.writeframes(pcm)
        return cls.from_wav(buffer.getvalue())


@runtime_checkable
class Synthesizer(Protocol):
    """Turns text into speech at a speaking rate (1.0 is the voice's normal rate).

    Implementations are context managers whose :meth:`close` releases the
    engine or client; after it, :meth:`synthesize` raises
    :class:`ClosedError`.
    """

    def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Audio:
        """Speech for ``text``, ``speaking_rate`` x the voice's normal speed, in [0.25, 2.0]."""
        ...

    def close(self) -> None:
        """Release the backend; calling it twice is harmless."""
        ...


class SpeakingRates(Mapping[str, float]):
    """The speaking-rate multiplier for each rate level of the arms.

    Parameters
    ----------
    multipliers : mapping of str to float, optional
        Rate level (an arm's ``rate``) to multiplier, each in [0.25, 2.0].
        Defaults to the study's slow=0.80, normal=1.20, fast=1.60.

    Examples
    --------
    >>> SpeakingRates()
    SpeakingRates({'slow': 0.8, 'normal': 1.2, 'fast': 1.6})
    >>> SpeakingRates().for_arm("normal")
    1.2
    >>> SpeakingRates({"slow": 2.5})  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    speechbandit...InvalidArgumentError: speaking rate for 'slow': ... got 2.5
    """

    __slots__ = ("_multipliers",)

    def __init__(self, multipliers: Mapping[str, float] | None = None) -> None:
        source = STUDY_SPEAKING_RATES if multipliers is None else multipliers
        if not isinstance(source, Mapping):
            raise InvalidArgumentError(
                f"multipliers must be a mapping of rate level to multiplier, got {source!r}"
            )
        if not source:
            raise InvalidArgumentError("multipliers is empty: give at least one rate level")
        checked: dict[str, float] = {}
        for level, value in source.items():
            if not isinstance(level, str) or not level.strip():
                raise InvalidArgumentError(
                    f"a rate level must be a non-empty string, got {level!r}"
                )
            try:
                checked[level] = check_speaking_rate(value)
            except InvalidArgumentError as exc:
                raise InvalidArgumentError(f"speaking rate for {level!r}: {exc}") from None
        self._multipliers = checked

    def __getitem__(self, level: str) -> float:
        try:
            return self._multipliers[level]
        except (KeyError, TypeError):
            raise UnknownNameError(
                f"no speaking rate for rate level {level!r}; the levels are "
                f"{', '.join(self._multipliers)}"
            ) from None

    def __contains__(self, level: object) -> bool:
        return level in self._multipliers

    def get(self, level: str, default: Any = None) -> Any:
        """The multiplier for ``level``, or ``default`` if it has none."""
        return self._multipliers.get(level, default)

    def __iter__(self) -> Iterator[str]:
        return iter(self._multipliers)

    def __len__(self) -> int:
        return len(self._multipliers)

    def __repr__(self) -> str:
        return f"SpeakingRates({self._multipliers!r})"

    def __eq__(self, other: object) -> bool:
        if isinstance(other, SpeakingRates):
            return self._multipliers == other._multipliers
        return NotImplemented

    def __hash__(self) -> int:
        return hash(tuple(self._multipliers.items()))

    def for_arm(self, arm: Any) -> float:
        """The multiplier for an arm (anything with a ``rate``) or a rate level."""
        if isinstance(arm, str):
            return self[arm]
        level = getattr(arm, "rate", None)
        if not isinstance(level, str):
            raise UnknownNameError(f"{arm!r} has no rate level: it is not a SpeechArm")
        return self[level]


__getattr__ = renamed_names(
    __name__,
    globals(),
    {"check_text": "check_speech_text"},
    then=_renamed(
        __name__,
        "InvalidAudioError",
        "InvalidSpeakingRateError",
        "SynthesisError",
        "SynthesisRejectedError",
        "SynthesizerAuthError",
        "SynthesizerClosedError",
        "SynthesizerNotFoundError",
        "SynthesizerUnavailableError",
        "UnknownRateError",
    ),
)
