"""Google Cloud Text-to-Speech, as the field study used it (extra ``google``).

Needs ``pip install 'speechbandit[google]'`` (google-cloud-texttospeech) and
Google Cloud credentials; the client is imported only when a
:class:`GoogleTTS` is made.
"""

from __future__ import annotations

from .synthesizer import DEFAULT_LANGUAGE_CODE, GoogleTTS, prosody_ssml

__all__ = ["DEFAULT_LANGUAGE_CODE", "GoogleTTS", "prosody_ssml"]
