"""GoogleTTS: Google Cloud Text-to-Speech at a speaking-rate multiplier."""

from __future__ import annotations

import os
import re
import time
from types import ModuleType
from typing import Any, Final
from xml.sax.saxutils import escape

from ..._extras import require
from ...checks import check_flag, number
from ...closable import Closable
from ...errors import (
    AdapterError,
    AuthError,
    ClosedError,
    InvalidArgumentError,
    InvalidDataError,
    RequestRejectedError,
    UnavailableError,
)
from ..speech import Audio, check_speaking_rate, check_speech_text

__all__ = ["DEFAULT_LANGUAGE_CODE", "GoogleTTS", "prosody_ssml"]

# Characters XML 1.0 does not allow, even escaped.
_XML_ILLEGAL: Final = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ufffe\uffff]")

#: The study's robot spoke Japanese.
DEFAULT_LANGUAGE_CODE: Final = "ja-JP"


def prosody_ssml(text: str, speaking_rate: float) -> str:
    """SSML that speaks ``text`` at ``speaking_rate`` x normal speed.

    Examples
    --------
    >>> prosody_ssml("Exit A & B", 0.8)
    '<speak><prosody rate="80%">Exit A &amp; B</prosody></speak>'
    """
    percent = f"{check_speaking_rate(speaking_rate) * 100:.6g}"
    text = check_speech_text(text)
    bad = _XML_ILLEGAL.search(text)
    if bad is not None:
        raise InvalidArgumentError(
            f"text holds the control character {bad.group()!r}, which SSML (XML) cannot carry"
        )
    return f'<speak><prosody rate="{percent}%">{escape(text)}</prosody></speak>'


def _texttospeech() -> ModuleType:
    return require("google.cloud.texttospeech", "google")


_SECONDS = number(low=0, low_open=True, high=86400)
_SECONDS_OR_ZERO = number(low=0, high=86400)
_SAMPLE_RATE = number(integer=True, low=8000, high=48000)
_RETRIES = number(integer=True, low=0, high=10)


def _check_seconds(name: str, value: object, *, allow_zero: bool = False) -> float:
    return (_SECONDS_OR_ZERO if allow_zero else _SECONDS)(name, value)


class GoogleTTS(Closable):
    """A :class:`~speechbandit.adapters.speech.Synthesizer` on Google Cloud TTS.

    The multiplier goes to ``AudioConfig.speaking_rate`` (or, with
    ``ssml=True``, into ``<prosody rate="...%">``); audio comes back as
    LINEAR16 WAV.

    Parameters
    ----------
    client : google.cloud.texttospeech.TextToSpeechClient, optional
        The client to use; it stays yours (``close()`` leaves it open). Without
        one, a client is made from ``credentials_file`` or the application
        default credentials, and closed by ``close()``.
    language_code : str, default "ja-JP"
        BCP-47 language of the voice.
    voice_name : str, optional
        A voice such as ``"ja-JP-Neural2-B"``; by default Google picks one
        for ``language_code``.
    ssml : bool, default False
        Send the rate as SSML prosody rather than ``AudioConfig.speaking_rate``.
    sample_rate_hertz : int, default 24000
        Requested sample rate (Google resamples).
    credentials_file : path, optional
        A service-account JSON key for the client made here.
    timeout : float, default 10.0
        Seconds per request.
    max_retries : int, default 2
        Extra attempts after an unavailable, overloaded or timed-out service.
    backoff : float, default 0.25
        Seconds before the first retry, doubled for each next one.

    Examples
    --------
    See ``docs/adapters-tts.md``; the request for one utterance is
    ``GoogleTTS(client=...).build_request("...", speaking_rate=1.2)``.
    """

    def __init__(
        self,
        *,
        client: Any = None,
        language_code: str = DEFAULT_LANGUAGE_CODE,
        voice_name: str | None = None,
        ssml: bool = False,
        sample_rate_hertz: int = 24000,
        credentials_file: str | os.PathLike[str] | None = None,
        timeout: float = 10.0,
        max_retries: int = 2,
        backoff: float = 0.25,
    ) -> None:
        if not isinstance(language_code, str) or not language_code.strip():
            raise InvalidArgumentError(f"language_code must be like 'ja-JP', got {language_code!r}")
        if voice_name is not None and (not isinstance(voice_name, str) or not voice_name.strip()):
            raise InvalidArgumentError(
                f"voice_name must be a voice name or None, got {voice_name!r}"
            )
        check_flag("ssml", ssml)
        sample_rate_hertz = int(_SAMPLE_RATE("sample_rate_hertz", sample_rate_hertz))
        max_retries = int(_RETRIES("max_retries", max_retries))
        if client is not None and credentials_file is not None:
            raise InvalidArgumentError("give either client or credentials_file, not both")
        self.language_code = language_code
        self.voice_name = voice_name
        self.ssml = ssml
        self.sample_rate_hertz = sample_rate_hertz
        self.timeout = _check_seconds("timeout", timeout)
        self.max_retries = max_retries
        self.backoff = _check_seconds("backoff", backoff, allow_zero=True)
        self._tts = _texttospeech()
        self._owns_client = client is None
        self._client = client if client is not None else self._make_client(credentials_file)
        self._closed = False

    def _make_client(self, credentials_file: str | os.PathLike[str] | None) -> Any:
        auth_exceptions = require("google.auth.exceptions", "google")
        try:
            if credentials_file is not None:
                return self._tts.TextToSpeechClient.from_service_account_file(
                    os.fspath(credentials_file)
                )
            return self._tts.TextToSpeechClient()
        except (auth_exceptions.GoogleAuthError, OSError, ValueError) as exc:
            raise AuthError(
                f"no usable Google Cloud credentials ({exc}); set GOOGLE_APPLICATION_CREDENTIALS, "
                "pass credentials_file, or pass a client",
                component="synthesizer",
            ) from exc

    def __repr__(self) -> str:
        return (
            f"GoogleTTS(language_code={self.language_code!r}, voice_name={self.voice_name!r}, "
            f"ssml={self.ssml})"
        )

    def close(self) -> None:
        """Refuse further synthesis; close the client if this object made it."""
        if self._closed:
            return
        self._closed = True
        if self._owns_client:
            self._client.transport.close()

    def build_request(self, text: str, *, speaking_rate: float = 1.0) -> Any:
        """The ``SynthesizeSpeechRequest`` that :meth:`synthesize` sends."""
        text = check_speech_text(text)
        rate = check_speaking_rate(speaking_rate)
        tts = self._tts
        voice = tts.VoiceSelectionParams(language_code=self.language_code)
        if self.voice_name is not None:
            voice.name = self.voice_name
        audio_config = tts.AudioConfig(
            audio_encoding=tts.AudioEncoding.LINEAR16, sample_rate_hertz=self.sample_rate_hertz
        )
        if self.ssml:
            # The rate lives in the markup only, so it is not applied twice.
            synthesis_input = tts.SynthesisInput(ssml=prosody_ssml(text, rate))
        else:
            synthesis_input = tts.SynthesisInput(text=text)
            audio_config.speaking_rate = rate
        return tts.SynthesizeSpeechRequest(
            input=synthesis_input, voice=voice, audio_config=audio_config
        )

    def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Audio:
        """Speak ``text`` at ``speaking_rate`` x the voice's normal speed; a WAV :class:`Audio`."""
        if self._closed:
            raise ClosedError("this GoogleTTS is closed", component="synthesizer")
        request = self.build_request(text, speaking_rate=speaking_rate)
        attempt = 0
        while True:
            try:
                response = self._client.synthesize_speech(
                    request=request, timeout=self.timeout, retry=None
                )
                break
            except Exception as exc:
                error = _map_error(exc)
                if error is None:
                    raise
                if not isinstance(error, UnavailableError) or attempt >= self.max_retries:
                    raise error from exc
            time.sleep(self.backoff * 2**attempt)
            attempt += 1
        content = bytes(response.audio_content)
        try:
            if content[:4] == b"RIFF":
                return Audio.from_wav(content)
            return Audio.from_pcm(content, sample_rate=self.sample_rate_hertz)
        except InvalidDataError as exc:
            raise AdapterError(
                f"Google TTS sent unusable audio: {exc}", component="synthesizer"
            ) from exc


def _map_error(exc: Exception) -> AdapterError | None:
    """Our error for a Google client error, or None for anything else."""
    core = require("google.api_core.exceptions", "google")
    auth = require("google.auth.exceptions", "google")
    transient = (
        core.TooManyRequests,
        core.ServiceUnavailable,
        core.InternalServerError,
        core.GatewayTimeout,
        core.BadGateway,
        core.RetryError,
    )
    if isinstance(exc, transient):
        return UnavailableError(f"Google TTS is unavailable: {exc}", component="synthesizer")
    if isinstance(exc, (core.Unauthorized, core.Forbidden)):
        return AuthError(f"Google TTS refused the credentials: {exc}", component="synthesizer")
    if isinstance(exc, core.ClientError):
        return RequestRejectedError(
            f"Google TTS rejected the request: {exc}", component="synthesizer"
        )
    if isinstance(exc, core.GoogleAPIError):
        return AdapterError(f"Google TTS failed: {exc}", component="synthesizer")
    if isinstance(exc, auth.TransportError):
        return UnavailableError(f"cannot reach Google TTS: {exc}", component="synthesizer")
    if isinstance(exc, auth.GoogleAuthError):
        return AuthError(f"Google TTS credentials failed: {exc}", component="synthesizer")
    try:
        requests = require("requests", "google")
    except ImportError:
        return None
    # The REST transport lets the HTTP library's connection errors through.
    if isinstance(exc, requests.RequestException):
        return UnavailableError(f"cannot reach Google TTS: {exc}", component="synthesizer")
    return None
