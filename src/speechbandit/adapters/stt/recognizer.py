"""The :class:`Recognizer` protocol, its errors, and the phrases a guide robot expects to hear.

Errors::

    AdapterError
    └── RecognitionError                  a recognizer failed
        ├── RecognizerClosedError         used after close() (also a ClosedError)
        ├── RecognizerUnavailableError    the service is down, unreachable or too slow
        ├── RecognizerAuthError           no or bad credentials
        └── RecognitionRejectedError      the service refused the request (bad language, ...)
"""

from __future__ import annotations

import io
import re
import unicodedata
import wave
from collections.abc import Iterable
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np

from ...errors import AdapterError, ClosedError, InvalidArgumentError
from ..speech import Audio

__all__ = [
    "ASKING_PATTERNS",
    "GREETING_PHRASES",
    "THANKS_PHRASES",
    "RecognitionError",
    "RecognitionRejectedError",
    "Recognizer",
    "RecognizerAuthError",
    "RecognizerClosedError",
    "RecognizerUnavailableError",
    "check_language",
    "expected_phrases",
    "normalise_phrase",
    "pcm16",
    "place_names",
]


class RecognitionError(AdapterError):
    """A speech recognizer failed."""


class RecognizerClosedError(RecognitionError, ClosedError):
    """A recognizer was used after :meth:`close`."""


class RecognizerUnavailableError(RecognitionError):
    """The recognition service is down, unreachable, rate-limited or did not answer in time."""


class RecognizerAuthError(RecognitionError):
    """The recognition service has no credentials, or refused the ones given."""


class RecognitionRejectedError(RecognitionError):
    """The recognition service refused the request (an unknown language or model, ...)."""


@runtime_checkable
class Recognizer(Protocol):
    """Turns one utterance's audio into its words (``""``: nothing recognisable was said)."""

    def transcribe(self, audio: Audio, *, language: str = "en") -> str:
        """The words of ``audio``, in ``language`` (``"en"``, ``"ja"``, or ``"en-US"``...)."""
        ...

    def close(self) -> None:
        """Release the engine or client; calling it twice is harmless."""
        ...


_LANGUAGE: Final = re.compile(r"^[a-z]{2,3}(?:-[A-Za-z0-9]{2,8})*$")


def check_language(language: object) -> str:
    """``language`` if it is a language tag (``"en"``, ``"ja-JP"``), else InvalidArgumentError."""
    if not isinstance(language, str) or not _LANGUAGE.match(language):
        raise InvalidArgumentError(
            f"language must be a language tag such as 'en', 'ja' or 'en-US', got {language!r}"
        )
    return language


def check_audio(audio: object) -> Audio:
    """``audio`` if it is an :class:`~speechbandit.adapters.speech.Audio`."""
    if not isinstance(audio, Audio):
        raise InvalidArgumentError(f"audio must be an Audio (a WAV file), got {audio!r}")
    return audio


def pcm16(audio: Audio, sample_rate: int = 16000) -> bytes:
    """``audio`` as mono 16-bit little-endian PCM at ``sample_rate`` (resampled if need be)."""
    check_audio(audio)
    with wave.open(io.BytesIO(audio.wav), "rb") as reader:
        width, channels, rate = reader.getsampwidth(), reader.getnchannels(), reader.getframerate()
        raw = reader.readframes(reader.getnframes())
    if width != 2:
        raise InvalidArgumentError(f"audio must be 16-bit PCM, got {8 * width}-bit samples")
    samples = np.frombuffer(raw, dtype="<i2")
    if channels > 1:
        samples = samples.reshape(-1, channels).mean(axis=1)
    if rate != sample_rate:
        samples = _resample(samples.astype(np.float64), rate, sample_rate)
    return bytes(np.clip(np.rint(samples), -32768, 32767).astype("<i2").tobytes())


def _resample(samples: Any, rate: int, target: int) -> Any:
    """Band-limited resampling through the spectrum (scipy.signal takes seconds to import)."""
    count = len(samples)
    if count == 0:
        return samples
    out = max(1, round(count * target / rate))
    spectrum = np.fft.rfft(samples)
    kept = np.zeros(out // 2 + 1, dtype=complex)
    bins = min(len(kept), len(spectrum))
    kept[:bins] = spectrum[:bins]
    return np.fft.irfft(kept, out) * (out / count)


def normalise_phrase(text: str) -> str:
    """``text`` as a recogniser writes it: lower case, words only, single spaces.

    Examples
    --------
    >>> normalise_phrase("Where's the Café?  ")
    "where's the cafe"
    """
    plain = unicodedata.normalize("NFKD", text)
    plain = "".join(c for c in plain if not unicodedata.combining(c)).lower()
    plain = plain.replace("\u2019", "'")
    return " ".join(re.sub(r"[^a-z0-9' ]+", " ", plain).split())


#: Greetings a visitor may open with (English).
GREETING_PHRASES: Final = (
    "hello",
    "hi",
    "hi there",
    "hello there",
    "hello robot",
    "hi robot",
    "good morning",
    "good afternoon",
    "good evening",
    "excuse me",
)
#: Thanks and goodbyes (English).
THANKS_PHRASES: Final = (
    "thank you",
    "thanks",
    "thank you very much",
    "thanks a lot",
    "thank you bye",
    "bye",
    "bye bye",
    "goodbye",
    "see you",
    "okay thank you",
)
#: The route questions asked about each place (``{}``: the place).
ASKING_PATTERNS: Final = (
    "where is the {}",
    "where are the {}",
    "where is {}",
    "where can i find the {}",
    "how do i get to the {}",
    "is there a {}",
    "the {}",
)


def place_names(knowledge: Any) -> tuple[str, ...]:
    """The names a visitor may call the places of ``knowledge`` by, normalised, without "the".

    ``knowledge`` is a FacilityKnowledge, a Persona (its English knowledge
    base) or an iterable of place names.
    """
    names: list[str] = []
    base = knowledge
    bases = getattr(knowledge, "knowledge", None)
    if bases is not None and hasattr(bases, "get"):
        base = bases.get("en")
        if base is None:
            raise InvalidArgumentError("the persona has no English knowledge base")
    places = getattr(base, "places", None)
    if places is not None:
        for place in places:
            names.append(place.name)
            names.extend(place.keywords)
    elif isinstance(base, Iterable) and not isinstance(base, (str, bytes)):
        for name in base:
            if not isinstance(name, str) or not name.strip():
                raise InvalidArgumentError(f"a place name must be a non-empty string, got {name!r}")
            names.append(name)
    else:
        raise InvalidArgumentError(
            f"knowledge must be a FacilityKnowledge, a Persona or place names, got {knowledge!r}"
        )
    found: dict[str, None] = {}
    for name in names:
        place = normalise_phrase(name).removeprefix("the ")
        if place:
            found[place] = None
    return tuple(found)


def expected_phrases(knowledge: Any) -> tuple[str, ...]:
    """The English sentences a guide robot expects: route questions, greetings and thanks.

    For every place of the knowledge base (its name and each keyword):
    "where is the X", "where are the X", "how do I get to the X", "where
    can I find the X", "is there a X" and "the X"; then
    :data:`GREETING_PHRASES` and :data:`THANKS_PHRASES`. Normalised
    (:func:`normalise_phrase`), each once.

    Parameters
    ----------
    knowledge : FacilityKnowledge, Persona, or iterable of place names
        A :class:`~speechbandit.robot.Persona` gives its English knowledge base.

    Examples
    --------
    >>> from speechbandit.robot import SOTA_PERSONA
    >>> phrases = expected_phrases(SOTA_PERSONA)
    >>> "how do i get to the bookshop" in phrases, "thank you" in phrases
    (True, True)
    """
    phrases: dict[str, None] = {}
    for place in place_names(knowledge):
        for pattern in ASKING_PATTERNS:
            phrases[pattern.format(place)] = None
    for phrase in (*GREETING_PHRASES, *THANKS_PHRASES):
        phrases[phrase] = None
    return tuple(phrases)
