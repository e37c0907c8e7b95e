"""SphinxRecognizer: offline English with pocketsphinx's bundled en-us model (extra ``sphinx``)."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterable
from typing import Any

from ..._extras import require
from ...closable import Closable
from ...errors import InvalidArgumentError
from ..speech import Audio
from .recognizer import (
    ASKING_PATTERNS,
    GREETING_PHRASES,
    THANKS_PHRASES,
    RecognitionError,
    RecognitionRejectedError,
    RecognizerClosedError,
    check_audio,
    check_language,
    normalise_phrase,
    pcm16,
    place_names,
)

__all__ = ["SphinxRecognizer"]

logger = logging.getLogger("speechbandit.adapters.stt")


def _jsgf(phrases: tuple[str, ...], places: tuple[str, ...]) -> str:
    # The route questions share one rule of places: a grammar of patterns x places compiles
    # and searches in a fraction of the time the same sentences take listed one by one.
    rules = []
    top = []
    if phrases:
        rules.append(f"<said> = {' | '.join(phrases)};")
        top.append("<said>")
    if places:
        asking = " | ".join(pattern.format("<place>") for pattern in ASKING_PATTERNS)
        rules.append(f"<place> = {' | '.join(places)};")
        rules.append(f"<asking> = {asking};")
        top.append("<asking>")
    body = "\n".join(rules)
    return f"#JSGF V1.0;\ngrammar speechbandit;\npublic <utterance> = {' | '.join(top)};\n{body}\n"


class SphinxRecognizer(Closable):
    """A :class:`~speechbandit.adapters.stt.Recognizer` running pocketsphinx offline, in English.

    Without ``phrases`` it takes dictation with the bundled en-us language
    model (a vocabulary of about 130,000 words, and as accurate as a small
    model can be: well enough for keywords, not for prose). With ``phrases``
    it listens for those sentences only (a JSGF grammar), which it
    recognises reliably; anything else comes out as ``""`` or the nearest
    sentence. ``places`` adds the route questions about each place ("where
    is the X", "how do I get to the X", ...: :data:`ASKING_PATTERNS`).
    :meth:`for_persona` builds both from a knowledge base.

    Parameters
    ----------
    phrases : iterable of str, optional
        The sentences to expect. Each word must be in pocketsphinx's
        dictionary (CMUdict); an unknown word is an
        :class:`~speechbandit.InvalidArgumentError` naming it.
    places : iterable of str, optional
        Place names for the route questions (same rule for their words).

    Examples
    --------
    >>> from speechbandit.adapters.speech import Audio
    >>> with SphinxRecognizer(["where is the toilet", "thank you"]) as sphinx:
    ...     sphinx.transcribe(Audio.from_pcm(b"\\x00\\x00" * 8000, sample_rate=16000))
    ''
    """

    def __init__(
        self, phrases: Iterable[str] | None = None, *, places: Iterable[str] | None = None
    ) -> None:
        self._sphinx = require("pocketsphinx", "sphinx")
        said = self._check_list("phrases", phrases)
        where = tuple(p.removeprefix("the ") for p in self._check_list("places", places))
        grammar = phrases is not None or places is not None
        if grammar and not said and not where:
            raise InvalidArgumentError("phrases is empty: give the sentences to expect")
        self.places = where
        #: Every sentence the grammar holds (None: dictation).
        self.phrases: tuple[str, ...] | None = None
        if grammar:
            asked = [pattern.format(place) for place in where for pattern in ASKING_PATTERNS]
            self.phrases = tuple(dict.fromkeys((*said, *asked)))
        self._lock = threading.Lock()
        try:
            self._decoder: Any = (
                self._sphinx.Decoder(lm=None, loglevel="FATAL")
                if grammar
                else self._sphinx.Decoder(loglevel="FATAL")
            )
        except (RuntimeError, ValueError) as exc:
            raise RecognitionError(f"pocketsphinx cannot start: {exc}") from exc
        if grammar:
            words = {w for text in (*said, *where) for w in text.split()}
            unknown = sorted(w for w in words if self._decoder.lookup_word(w) is None)
            if unknown:
                raise InvalidArgumentError(
                    f"pocketsphinx's dictionary has no word {unknown[0]!r}"
                    + (f" (nor {', '.join(map(repr, unknown[1:]))})" if unknown[1:] else "")
                    + "; reword the phrases that use it"
                )
            try:
                self._decoder.add_jsgf_string("phrases", _jsgf(said, where))
                self._decoder.activate_search("phrases")
            except (RuntimeError, ValueError) as exc:
                raise RecognitionError(f"pocketsphinx cannot read the grammar: {exc}") from exc
        self._closed = False

    @classmethod
    def _check_list(cls, name: str, values: Iterable[str] | None) -> tuple[str, ...]:
        if values is None:
            return ()
        if isinstance(values, str) or not isinstance(values, Iterable):
            raise InvalidArgumentError(f"{name} must be a list of sentences, not one string")
        return tuple(dict.fromkeys(cls._check_phrase(p) for p in values))

    @staticmethod
    def _check_phrase(phrase: object) -> str:
        if not isinstance(phrase, str):
            raise InvalidArgumentError(f"a phrase must be a string, got {phrase!r}")
        text = normalise_phrase(phrase)
        if not text:
            raise InvalidArgumentError(f"the phrase {phrase!r} has no words")
        if any(ch.isdigit() for ch in text):
            raise InvalidArgumentError(f"spell out the numbers in the phrase {phrase!r}")
        return text

    @classmethod
    def for_persona(cls, persona: Any) -> SphinxRecognizer:
        """A recognizer expecting :func:`expected_phrases` of ``persona`` (or a knowledge base).

        The greetings, the thanks, and the route questions about every place
        and keyword; names with a word pocketsphinx does not know (or a
        number) are left out (logged).
        """
        sphinx = require("pocketsphinx", "sphinx")
        probe = sphinx.Decoder(lm=None, loglevel="FATAL")
        usable = []
        for name in place_names(persona):
            if any(ch.isdigit() for ch in name) or any(
                probe.lookup_word(word) is None for word in name.split()
            ):
                logger.info("left out of the grammar (an unknown word): %r", name)
                continue
            usable.append(name)
        return cls((*GREETING_PHRASES, *THANKS_PHRASES), places=usable)

    def __repr__(self) -> str:
        what = "dictation" if self.phrases is None else f"{len(self.phrases)} phrases"
        return f"SphinxRecognizer({what})"

    def close(self) -> None:
        """Refuse further recognition; idempotent."""
        self._closed = True

    def transcribe(self, audio: Audio, *, language: str = "en") -> str:
        """The words of ``audio`` (English only), normalised; ``""`` if none were recognised."""
        if self._closed:
            raise RecognizerClosedError("this SphinxRecognizer is closed")
        check_audio(audio)
        if not check_language(language).lower().startswith("en"):
            raise RecognitionRejectedError(
                f"pocketsphinx's bundled model hears English only, not {language!r}"
            )
        raw = pcm16(audio, 16000)
        with self._lock:
            try:
                self._decoder.start_utt()
                self._decoder.process_raw(raw, full_utt=True)
                self._decoder.end_utt()
                hypothesis = self._decoder.hyp()
            except (RuntimeError, ValueError) as exc:
                raise RecognitionError(f"pocketsphinx failed: {exc}") from exc
        if hypothesis is None:
            return ""
        words = [w for w in str(hypothesis.hypstr).split() if not w.startswith(("<", "["))]
        return " ".join(words)
