"""GoogleTTS: real request objects, the real client over REST against a loopback server."""

from __future__ import annotations

import base64
import json
import os
import socket
import sys
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from speechbandit import MissingExtraError
from speechbandit.adapters.speech import Audio, SpeakingRates, Synthesizer
from speechbandit.errors import (
    AdapterError,
    AuthError,
    ClosedError,
    InvalidArgumentError,
    RequestRejectedError,
    UnavailableError,
)
from speechbandit.testing.http import StubReply, StubRequest, StubServer

try:
    from google.cloud import texttospeech as tts
except ImportError:
    # CI must run these against the real client, so there a missing extra fails.
    if os.environ.get("CI"):
        raise
    pytest.skip("google-cloud-texttospeech is not installed", allow_module_level=True)

from google.auth.credentials import AnonymousCredentials  # noqa: E402
from google.cloud.texttospeech_v1.services.text_to_speech.transports.rest import (  # noqa: E402
    TextToSpeechRestTransport,
)

from speechbandit.adapters.google_tts import GoogleTTS, prosody_ssml  # noqa: E402

# What the fake service answers: (status, JSON body, delay in seconds).
Reply = tuple[int, dict[str, Any], float]


class FakeTTSService:
    """A loopback HTTP server speaking enough of texttospeech.googleapis.com v1 REST."""

    def __init__(self) -> None:
        self.requests: list[tuple[str, dict[str, Any]]] = []
        self.replies: list[Reply] = []
        self.default: Callable[[dict[str, Any]], Reply] = self.wav_reply
        self.stub = StubServer(self.respond)

    def respond(self, request: StubRequest) -> StubReply:
        self.requests.append((request.path, request.body))
        status, payload, delay = self.replies.pop(0) if self.replies else self.default(request.body)
        return StubReply(status, payload, delay=delay)

    @staticmethod
    def wav_reply(body: dict[str, Any]) -> Reply:
        rate = body["audioConfig"].get("sampleRateHertz", 24000)
        audio = Audio.from_pcm(b"\x00\x01" * (rate // 2), sample_rate=rate)
        return 200, {"audioContent": base64.b64encode(audio.wav).decode()}, 0.0

    @staticmethod
    def error(status: int, code: str) -> Reply:
        return status, {"error": {"code": status, "message": f"injected {code}", "status": code}}, 0

    def client(self) -> Any:
        transport = TextToSpeechRestTransport(
            host=self.stub.host,
            url_scheme="http",
            credentials=AnonymousCredentials(),
        )
        return tts.TextToSpeechClient(transport=transport)

    def close(self) -> None:
        self.stub.close()


@pytest.fixture
def service() -> Iterator[FakeTTSService]:
    fake = FakeTTSService()
    yield fake
    fake.close()


@pytest.fixture
def client(service: FakeTTSService) -> Iterator[Any]:
    made = service.client()
    yield made
    made.transport.close()


def test_request_carries_rate_linear16_and_japanese_voice(client: Any) -> None:
    """The real SynthesizeSpeechRequest has the multiplier, LINEAR16 and a ja-JP voice."""
    request = GoogleTTS(client=client).build_request("トイレは二階です。", speaking_rate=1.2)
    assert isinstance(request, tts.SynthesizeSpeechRequest)
    assert request.input.text == "トイレは二階です。"
    assert request.voice.language_code == "ja-JP"
    assert request.audio_config.audio_encoding == tts.AudioEncoding.LINEAR16
    assert request.audio_config.speaking_rate == pytest.approx(1.2)
    named = GoogleTTS(client=client, voice_name="ja-JP-Neural2-B").build_request("x")
    assert named.voice.name == "ja-JP-Neural2-B"


def test_ssml_option_puts_the_rate_in_prosody_only(client: Any) -> None:
    """With ssml=True the rate is a prosody percentage and speaking_rate stays unset."""
    request = GoogleTTS(client=client, ssml=True).build_request("A < B", speaking_rate=0.8)
    assert request.input.ssml == '<speak><prosody rate="80%">A &lt; B</prosody></speak>'
    assert request.input.text == ""
    assert request.audio_config.speaking_rate == 0.0
    assert prosody_ssml("x", 1.6) == '<speak><prosody rate="160%">x</prosody></speak>'


def test_study_rates_reach_the_service(service: FakeTTSService, client: Any) -> None:
    """Each study multiplier arrives in the JSON body and the WAV reply is parsed."""
    with GoogleTTS(client=client, voice_name="ja-JP-Neural2-B") as synth:
        assert isinstance(synth, Synthesizer)
        for level in ("slow", "normal", "fast"):
            audio = synth.synthesize("こんにちは", speaking_rate=SpeakingRates()[level])
            assert audio.sample_rate == 24000 and audio.duration == pytest.approx(0.5)
    assert [path for path, _ in service.requests] == ["/v1/text:synthesize"] * 3
    assert [body["audioConfig"]["speakingRate"] for _, body in service.requests] == [
        pytest.approx(0.8),
        pytest.approx(1.2),
        pytest.approx(1.6),
    ]
    first = service.requests[0][1]
    assert first["voice"] == {"languageCode": "ja-JP", "name": "ja-JP-Neural2-B"}
    assert first["audioConfig"]["audioEncoding"] == "LINEAR16"
    assert first["input"] == {"text": "こんにちは"}


def test_headerless_pcm_is_wrapped_at_the_requested_rate(
    service: FakeTTSService, client: Any
) -> None:
    """Raw LINEAR16 samples without a WAV header become a WAV at sample_rate_hertz."""
    pcm = base64.b64encode(b"\x00\x00" * 16000).decode()
    service.replies.append((200, {"audioContent": pcm}, 0.0))
    audio = GoogleTTS(client=client, sample_rate_hertz=16000).synthesize("hi")
    assert audio.wav[:4] == b"RIFF" and audio.duration == pytest.approx(1.0)
    service.replies.append((200, {"audioContent": base64.b64encode(b"\x00").decode()}, 0.0))
    with pytest.raises(AdapterError, match="unusable audio"):
        GoogleTTS(client=client).synthesize("hi")


def test_transient_errors_are_retried_a_bounded_number_of_times(
    service: FakeTTSService, client: Any
) -> None:
    """503 and 429 are retried up to max_retries, then raise UnavailableError."""
    synth = GoogleTTS(client=client, max_retries=2, backoff=0.01)
    service.replies += [service.error(503, "UNAVAILABLE"), service.error(429, "RESOURCE_EXHAUSTED")]
    assert synth.synthesize("hi").duration == pytest.approx(0.5)
    assert len(service.requests) == 3
    service.requests.clear()
    service.replies += [service.error(500, "INTERNAL")] * 3
    with pytest.raises(UnavailableError, match="unavailable"):
        synth.synthesize("hi")
    assert len(service.requests) == 3


@pytest.mark.parametrize(
    ("status", "code", "error"),
    [
        (400, "INVALID_ARGUMENT", RequestRejectedError),
        (404, "NOT_FOUND", RequestRejectedError),
        (401, "UNAUTHENTICATED", AuthError),
        (403, "PERMISSION_DENIED", AuthError),
    ],
)
def test_client_errors_map_without_retry(
    service: FakeTTSService, client: Any, status: int, code: str, error: type[Exception]
) -> None:
    """A refused request maps to our error type at once, with no retry."""
    service.replies.append(service.error(status, code))
    with pytest.raises(error, match="injected|credentials"):
        GoogleTTS(client=client, max_retries=3, backoff=0.01).synthesize("hi")
    assert len(service.requests) == 1


def test_timeout_and_refused_connection_map_to_unavailable(
    service: FakeTTSService, client: Any
) -> None:
    """A reply slower than timeout, or a closed port, is UnavailableError."""
    service.replies.append((200, {}, 5.0))
    with pytest.raises(UnavailableError):
        GoogleTTS(client=client, timeout=0.2, max_retries=0).synthesize("hi")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    dead = tts.TextToSpeechClient(
        transport=TextToSpeechRestTransport(
            host=f"127.0.0.1:{port}", url_scheme="http", credentials=AnonymousCredentials()
        )
    )
    with GoogleTTS(client=dead, max_retries=1, backoff=0.01) as synth:
        with pytest.raises(UnavailableError, match="cannot reach"):
            synth.synthesize("hi")
    dead.transport.close()


def test_bad_input_is_refused_before_sending(service: FakeTTSService, client: Any) -> None:
    """Out-of-range rates, empty text and bad options raise before any request."""
    synth = GoogleTTS(client=client)
    for rate in (0.2, 2.01, float("nan"), "fast"):
        with pytest.raises(InvalidArgumentError):
            synth.synthesize("hi", speaking_rate=rate)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="empty"):
        synth.synthesize("   ")
    for kwargs in (
        {"language_code": ""},
        {"voice_name": ""},
        {"sample_rate_hertz": 100},
        {"max_retries": -1},
        {"timeout": 0},
        {"backoff": float("inf")},
        {"credentials_file": "key.json"},
    ):
        with pytest.raises(ValueError):
            GoogleTTS(client=client, **kwargs)
    assert service.requests == []


def test_closed_synthesizer_refuses_and_leaves_a_given_client_open(
    service: FakeTTSService, client: Any
) -> None:
    """After close() synthesize raises; a client passed in still works."""
    synth = GoogleTTS(client=client)
    synth.close()
    synth.close()
    with pytest.raises(ClosedError):
        synth.synthesize("hi")
    assert GoogleTTS(client=client).synthesize("hi").duration == pytest.approx(0.5)


def test_missing_credentials_raise_an_auth_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Any
) -> None:
    """Without credentials, making the default client raises AuthError."""
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(tmp_path / "missing.json"))
    with pytest.raises(AuthError, match="GOOGLE_APPLICATION_CREDENTIALS"):
        GoogleTTS()
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(AuthError, match="credentials"):
        GoogleTTS(credentials_file=tmp_path / "bad.json")


def test_missing_extra_names_google(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without google-cloud-texttospeech, GoogleTTS names the 'google' extra."""
    monkeypatch.setitem(sys.modules, "google.cloud.texttospeech", None)
    with pytest.raises(MissingExtraError, match=r"pip install '\.\[google\]'"):
        GoogleTTS(client=object())


def test_close_closes_a_client_it_made(monkeypatch: pytest.MonkeyPatch, tmp_path: Any) -> None:
    """A client GoogleTTS made from the default credentials is closed by close()."""
    key = tmp_path / "user.json"
    key.write_text(
        json.dumps(
            {
                "type": "authorized_user",
                "client_id": "c",
                "client_secret": "s",
                "refresh_token": "r",
            }
        )
    )
    monkeypatch.setenv("GOOGLE_APPLICATION_CREDENTIALS", str(key))
    synth = GoogleTTS()
    made = synth._client
    synth.close()
    with pytest.raises(ValueError, match="closed channel"):
        made.synthesize_speech(request=synth.build_request("x"), timeout=1)
