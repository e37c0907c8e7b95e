"""Offline speech with espeak-ng: the embedded default :class:`Synthesizer`.

espeak-ng (Debian/Ubuntu package ``espeak-ng``) runs as a subprocess, one per
utterance; no Python dependency is needed.
"""

from __future__ import annotations

from .synthesizer import DEFAULT_WORDS_PER_MINUTE, EspeakTTS

__all__ = ["DEFAULT_WORDS_PER_MINUTE", "EspeakTTS"]
