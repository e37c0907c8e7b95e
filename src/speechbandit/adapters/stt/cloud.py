"""Recognizers on a service: Google Cloud Speech-to-Text (the study's) and OpenAI's transcriptions.

:class:`GoogleRecognizer` (extra ``google``) sends one utterance to
``Recognize`` as 16 kHz LINEAR16; ``endpoint`` points it at another host
(a local emulator over plain gRPC). :class:`OpenAIRecognizer` (extra
``openai``) posts the WAV file to ``audio.transcriptions``; ``base_url``
points it at any Whisper-compatible server (a local whisper.cpp or
faster-whisper, so nothing leaves the building).
"""

from __future__ import annotations

import os
from typing import Any, Final

from ..._extras import require
from ...checks import number
from ...closable import Closable
from ...errors import InvalidArgumentError
from ..speech import Audio
from .recognizer import (
    RecognitionError,
    RecognitionRejectedError,
    RecognizerAuthError,
    RecognizerClosedError,
    RecognizerUnavailableError,
    check_audio,
    check_language,
    pcm16,
)

__all__ = ["GOOGLE_LANGUAGE_CODES", "GoogleRecognizer", "OpenAIRecognizer"]

#: The short language tags and the Speech-to-Text codes they stand for.
GOOGLE_LANGUAGE_CODES: Final = {"en": "en-US", "ja": "ja-JP"}

_TIMEOUT = number(low=0.0, low_open=True, high=600.0)
_RETRIES = number(integer=True, low=0, high=10)


def _check_endpoint(endpoint: object) -> str:
    if not isinstance(endpoint, str) or ":" not in endpoint or endpoint.count("/"):
        raise InvalidArgumentError(f"endpoint must be HOST:PORT, got {endpoint!r}")
    return endpoint


class GoogleRecognizer(Closable):
    """Google Cloud Speech-to-Text v1, one utterance per ``Recognize`` call.

    Parameters
    ----------
    client : speech_v1.SpeechClient, optional
        A client of your own (the recognizer does not close it). Without one,
        a client is made from ``credentials_file`` or the application default
        credentials, or, with ``endpoint``, over a plain gRPC channel to it.
    endpoint : str, optional
        ``HOST:PORT`` of a Speech service without TLS (a local emulator).
    credentials_file : path, optional
        A service-account key file.
    model : str, optional
        The recognition model (``"latest_short"`` suits one-sentence turns).
    timeout : float
        Seconds one request may take.
    """

    def __init__(
        self,
        *,
        client: Any = None,
        endpoint: str | None = None,
        credentials_file: str | os.PathLike[str] | None = None,
        model: str | None = None,
        timeout: float = 10.0,
    ) -> None:
        given = [n for n, v in (("client", client), ("endpoint", endpoint)) if v is not None]
        if credentials_file is not None:
            given.append("credentials_file")
        if len(given) > 1:
            raise InvalidArgumentError(f"give one of client, endpoint, credentials_file: {given}")
        if model is not None and (not isinstance(model, str) or not model.strip()):
            raise InvalidArgumentError(f"model must be a model name or None, got {model!r}")
        self.model = model
        self.timeout = float(_TIMEOUT("timeout", timeout))
        self.endpoint = None if endpoint is None else _check_endpoint(endpoint)
        self._speech = require("google.cloud.speech_v1", "google")
        self._owns_client = client is None
        self._client = client if client is not None else self._make_client(credentials_file)
        self._closed = False

    def _make_client(self, credentials_file: str | os.PathLike[str] | None) -> Any:
        speech = self._speech
        if self.endpoint is not None:
            grpc = require("grpc", "google")
            transports = require("google.cloud.speech_v1.services.speech.transports", "google")
            channel = grpc.insecure_channel(self.endpoint)
            return speech.SpeechClient(transport=transports.SpeechGrpcTransport(channel=channel))
        auth_exceptions = require("google.auth.exceptions", "google")
        try:
            if credentials_file is not None:
                return speech.SpeechClient.from_service_account_file(os.fspath(credentials_file))
            return speech.SpeechClient()
        except (auth_exceptions.GoogleAuthError, OSError, ValueError) as exc:
            raise RecognizerAuthError(
                f"no usable Google Cloud credentials ({exc}); set GOOGLE_APPLICATION_CREDENTIALS, "
                "pass credentials_file, or pass a client"
            ) from exc

    def __repr__(self) -> str:
        return f"GoogleRecognizer(endpoint={self.endpoint!r}, model={self.model!r})"

    def close(self) -> None:
        """Refuse further recognition; close the client if this object made it."""
        if self._closed:
            return
        self._closed = True
        if self._owns_client:
            self._client.transport.close()

    def build_request(self, audio: Audio, *, language: str = "en") -> Any:
        """The ``RecognizeRequest`` that :meth:`transcribe` sends."""
        check_audio(audio)
        tag = check_language(language)
        code = GOOGLE_LANGUAGE_CODES.get(tag, tag)
        speech = self._speech
        config = speech.RecognitionConfig(
            encoding=speech.RecognitionConfig.AudioEncoding.LINEAR16,
            sample_rate_hertz=16000,
            language_code=code,
            enable_automatic_punctuation=True,
        )
        if self.model is not None:
            config.model = self.model
        return speech.RecognizeRequest(
            config=config, audio=speech.RecognitionAudio(content=pcm16(audio, 16000))
        )

    def transcribe(self, audio: Audio, *, language: str = "en") -> str:
        """The best transcript of ``audio`` (the results joined), ``""`` if none."""
        if self._closed:
            raise RecognizerClosedError("this GoogleRecognizer is closed")
        request = self.build_request(audio, language=language)
        try:
            response = self._client.recognize(request=request, timeout=self.timeout, retry=None)
        except Exception as exc:
            error = _map_google_error(exc)
            if error is None:
                raise
            raise error from exc
        parts = [r.alternatives[0].transcript.strip() for r in response.results if r.alternatives]
        return " ".join(p for p in parts if p)


def _map_google_error(exc: Exception) -> RecognitionError | None:
    core = require("google.api_core.exceptions", "google")
    auth = require("google.auth.exceptions", "google")
    transient = (
        core.TooManyRequests,
        core.ServiceUnavailable,
        core.InternalServerError,
        core.GatewayTimeout,
        core.BadGateway,
        core.DeadlineExceeded,
        core.RetryError,
    )
    if isinstance(exc, transient):
        return RecognizerUnavailableError(f"Google Speech-to-Text is unavailable: {exc}")
    if isinstance(exc, (core.Unauthorized, core.Forbidden, core.Unauthenticated)):
        return RecognizerAuthError(f"Google Speech-to-Text refused the credentials: {exc}")
    if isinstance(exc, core.ClientError):
        return RecognitionRejectedError(f"Google Speech-to-Text rejected the request: {exc}")
    if isinstance(exc, core.GoogleAPIError):
        return RecognitionError(f"Google Speech-to-Text failed: {exc}")
    if isinstance(exc, auth.GoogleAuthError):
        return RecognizerAuthError(f"Google Speech-to-Text credentials failed: {exc}")
    return None


class OpenAIRecognizer(Closable):
    """OpenAI's ``audio.transcriptions`` (Whisper), or any server that speaks its API.

    Parameters
    ----------
    model : str
        ``"whisper-1"``, ``"gpt-4o-mini-transcribe"``, or a local server's model name.
    base_url : str, optional
        The API's root (``http://127.0.0.1:8080/v1`` for a local server).
    api_key : str, optional
        Default: ``OPENAI_API_KEY`` from the environment; a local server
        that needs none gets ``"none"``.
    client : openai.OpenAI, optional
        A client of your own (not closed by :meth:`close`).
    timeout : float
        Seconds one request may take.
    max_retries : int
        The client's retries of a failed request.
    """

    def __init__(
        self,
        model: str = "whisper-1",
        *,
        base_url: str | None = None,
        api_key: str | None = None,
        client: Any = None,
        timeout: float = 20.0,
        max_retries: int = 2,
    ) -> None:
        if not isinstance(model, str) or not model.strip():
            raise InvalidArgumentError(f"model must be a model name, got {model!r}")
        if client is not None and (base_url is not None or api_key is not None):
            raise InvalidArgumentError("give either client or base_url/api_key, not both")
        self.model = model
        self.timeout = float(_TIMEOUT("timeout", timeout))
        self.max_retries = int(_RETRIES("max_retries", max_retries))
        self._openai = require("openai", "openai")
        self._owns_client = client is None
        if client is None:
            key = api_key or os.environ.get("OPENAI_API_KEY")
            if key is None and base_url is None:
                raise RecognizerAuthError(
                    "no OpenAI API key: set OPENAI_API_KEY or pass api_key (or base_url "
                    "for a local server)"
                )
            client = self._openai.OpenAI(
                api_key=key or "none",
                base_url=base_url,
                timeout=self.timeout,
                max_retries=self.max_retries,
            )
        self.base_url = str(client.base_url)
        self._client = client
        self._closed = False

    def __repr__(self) -> str:
        return f"OpenAIRecognizer({self.model!r}, base_url={self.base_url!r})"

    def close(self) -> None:
        """Refuse further recognition; close the client if this object made it."""
        if self._closed:
            return
        self._closed = True
        if self._owns_client:
            self._client.close()

    def transcribe(self, audio: Audio, *, language: str = "en") -> str:
        """The transcript of ``audio`` (sent as a WAV file), ``""`` if none."""
        if self._closed:
            raise RecognizerClosedError("this OpenAIRecognizer is closed")
        check_audio(audio)
        tag = check_language(language).split("-")[0].lower()
        openai = self._openai
        try:
            result = self._client.audio.transcriptions.create(
                model=self.model,
                file=("speech.wav", audio.wav, "audio/wav"),
                language=tag,
                response_format="json",
            )
        except openai.AuthenticationError as exc:
            raise RecognizerAuthError(f"the transcription service refused the key: {exc}") from exc
        except (openai.APITimeoutError, openai.APIConnectionError, openai.RateLimitError) as exc:
            raise RecognizerUnavailableError(
                f"the transcription service is unavailable: {exc}"
            ) from exc
        except openai.InternalServerError as exc:
            raise RecognizerUnavailableError(f"the transcription service failed: {exc}") from exc
        except openai.APIStatusError as exc:
            raise RecognitionRejectedError(
                f"the transcription service rejected the request: {exc}"
            ) from exc
        except openai.OpenAIError as exc:
            raise RecognitionError(f"the transcription failed: {exc}") from exc
        text = getattr(result, "text", result)
        if not isinstance(text, str):
            raise RecognitionError(f"the transcription service sent no text: {result!r}")
        return text.strip()
