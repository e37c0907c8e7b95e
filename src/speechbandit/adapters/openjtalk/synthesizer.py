"""OpenJTalkTTS: Japanese speech from Open JTalk (pyopenjtalk-plus), at a speaking-rate multiplier.

pyopenjtalk-plus's wheel ships its dictionary and an HTS voice, so nothing is
downloaded. Its ``speed`` shortens the HMM frames themselves: ``speaking_rate``
1.6 lasts half as long as 0.8, as the study's Google voice did.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import logging
import re
import threading
from types import ModuleType
from typing import Final

import numpy as np

from ..._extras import require
from ...checks import number
from ...closable import Closable
from ..speech import (
    Audio,
    SynthesisError,
    SynthesizerClosedError,
    check_speaking_rate,
    check_text,
)

__all__ = ["OpenJTalkTTS", "has_kanji", "openjtalk_installed"]

logger = logging.getLogger("speechbandit.adapters.openjtalk")

# CJK unified ideographs (and extension A, and the compatibility block).
_KANJI: Final = re.compile("[\u3400-\u4dbf\u4e00-\u9fff\uf900-\ufaff]")
_HALF_TONE = number(low=-24.0, high=24.0)
_IMPORT_LOCK = threading.Lock()
_MODULE: list[ModuleType] = []


def has_kanji(text: str) -> bool:
    """Whether ``text`` holds a kanji (which espeak-ng reads out as "Chinese letter").

    Examples
    --------
    >>> has_kanji("トイレは二階です"), has_kanji("トイレはどこ"), has_kanji("toilet")
    (True, False, False)
    """
    return bool(_KANJI.search(text))


def openjtalk_installed() -> bool:
    """Whether pyopenjtalk-plus (the extra ``ja``) can be imported, without importing it."""
    return importlib.util.find_spec("pyopenjtalk") is not None


def _pyopenjtalk() -> ModuleType:
    """pyopenjtalk, imported once; its notice about ONNX Runtime goes to the log, not stdout."""
    with _IMPORT_LOCK:
        if not _MODULE:
            printed = io.StringIO()
            with contextlib.redirect_stdout(printed):
                module = require("pyopenjtalk", "ja")
            for line in printed.getvalue().splitlines():
                logger.debug("pyopenjtalk: %s", line)
            _MODULE.append(module)
        return _MODULE[0]


class OpenJTalkTTS(Closable):
    """A :class:`~speechbandit.adapters.speech.Synthesizer` speaking Japanese with Open JTalk.

    Parameters
    ----------
    half_tone : float
        Pitch shift in semitones (a childlike robot: +3 or so).

    Examples
    --------
    >>> with OpenJTalkTTS() as tts:  # doctest: +SKIP
    ...     slow = tts.synthesize("トイレは二階です。", speaking_rate=0.8)
    ...     fast = tts.synthesize("トイレは二階です。", speaking_rate=1.6)
    >>> round(slow.duration / fast.duration)  # doctest: +SKIP
    2
    """

    def __init__(self, *, half_tone: float = 0.0) -> None:
        self.half_tone = float(_HALF_TONE("half_tone", half_tone))
        self._jtalk = _pyopenjtalk()
        self._lock = threading.Lock()  # one Open JTalk engine per process, not thread-safe
        self._closed = False

    def __repr__(self) -> str:
        return f"OpenJTalkTTS(half_tone={self.half_tone:g})"

    def close(self) -> None:
        """Refuse further synthesis (the engine is the process's); idempotent."""
        self._closed = True

    def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Audio:
        """Speak ``text`` (Japanese) at ``speaking_rate`` x the voice's speed; a 48 kHz WAV."""
        if self._closed:
            raise SynthesizerClosedError("this OpenJTalkTTS is closed")
        text = check_text(text)
        rate = check_speaking_rate(speaking_rate)
        try:
            with self._lock:
                # No ONNX Runtime comes with the extra: skip its reading model for "何".
                samples, sample_rate = self._jtalk.tts(
                    text, speed=rate, half_tone=self.half_tone, predict_nani=False
                )
        except (RuntimeError, ValueError, UnicodeError) as exc:
            raise SynthesisError(f"Open JTalk failed: {exc}") from exc
        pcm = np.clip(np.rint(np.asarray(samples)), -32768, 32767).astype("<i2").tobytes()
        if not pcm:
            raise SynthesisError(f"Open JTalk gave no speech for {text!r}")
        return Audio.from_pcm(pcm, sample_rate=int(sample_rate))
