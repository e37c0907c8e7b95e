"""speechbandit.adapters.stt: espeak-ng speech recognised offline; the cloud clients for real."""

from __future__ import annotations

import email.parser
import email.policy
import json
import shutil
import threading
from collections.abc import Iterator
from concurrent import futures
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import numpy as np
import pytest

from speechbandit import AdapterError, InvalidArgumentError
from speechbandit.adapters.speech import Audio
from speechbandit.adapters.stt import (
    MicrophoneListener,
    RecognitionRejectedError,
    RecognizerAuthError,
    RecognizerClosedError,
    RecognizerUnavailableError,
    VoiceActivity,
    expected_phrases,
    pcm16,
)
from speechbandit.robot import SOTA_PERSONA
from speechbandit.robot.listener import EndOfInput, Utterance

from .kit_laws import check_listener

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="no espeak-ng")

#: What visitors say, as the robot's grammar (built from the persona) expects it.
SPOKEN = (
    "Where is the bookshop?",
    "How do I get to the food court?",
    "Hello robot",
    "Thank you very much",
)


@pytest.fixture(scope="module")
def voice() -> Any:
    from speechbandit.adapters.espeak import EspeakTTS

    # espeak-ng's American voice: pocketsphinx's bundled model is American English.
    return EspeakTTS("en-us")


@pytest.fixture(scope="module")
def sphinx() -> Any:
    pytest.importorskip("pocketsphinx")
    from speechbandit.adapters.stt import SphinxRecognizer

    recognizer = SphinxRecognizer.for_persona(SOTA_PERSONA)
    yield recognizer
    recognizer.close()


def _noisy(pcm: bytes, seed: int) -> bytes:
    """``pcm`` with a quiet hiss (-60 dBFS), as a room has."""
    samples = np.frombuffer(pcm, "<i2").astype(np.float64)
    hiss = np.random.default_rng(seed).normal(0.0, 32.0, samples.size)
    return bytes(np.clip(samples + hiss, -32768, 32767).astype("<i2").tobytes())


def _two_utterances(voice: Any, first: str, second: str, gap: float = 1.5) -> Audio:
    parts = [pcm16(voice.synthesize(text, speaking_rate=1.0)) for text in (first, second)]
    silence = bytes(2 * int(16000 * gap))
    return Audio.from_pcm(
        _noisy(silence[:16000] + parts[0] + silence + parts[1] + silence, seed=3),
        sample_rate=16000,
    )


@needs_espeak
def test_expected_phrases_spoken_by_espeak_are_recognised_offline(voice: Any, sphinx: Any) -> None:
    """The persona's grammar: at least 3 of 4 sentences synthesised by espeak-ng come back."""
    heard = [sphinx.transcribe(voice.synthesize(text, speaking_rate=0.9)) for text in SPOKEN]
    expected = [text.lower().strip("?").replace(",", "") for text in SPOKEN]
    right = sum(h == e for h, e in zip(heard, expected, strict=True))
    assert right >= 3, list(zip(heard, expected, strict=True))


@needs_espeak
@pytest.mark.parametrize("vad", ["energy", "webrtc"])
def test_a_wav_with_two_utterances_gives_two_utterances(voice: Any, sphinx: Any, vad: str) -> None:
    """VAD cuts at the pause; each utterance is recognised; the file's end ends the input."""
    if vad == "webrtc":
        pytest.importorskip("webrtcvad")
    wav = _two_utterances(voice, "Where is the bookshop?", "Thank you very much")
    events = check_listener(lambda: MicrophoneListener(sphinx, source=wav, vad=vad))
    assert events == [Utterance("where is the bookshop"), Utterance("thank you very much")]


def test_vad_pauses_shorter_than_the_pause_do_not_cut() -> None:
    """Two bursts 0.5 s apart are one utterance; 1.2 s apart, two; a click is noise."""
    rng = np.random.default_rng(5)
    burst = (rng.normal(0, 6000, 8000)).astype("<i2").tobytes()  # 0.5 s of loud noise
    click = (rng.normal(0, 6000, 80)).astype("<i2").tobytes()  # 5 ms
    quiet = bytes(2 * 8000)
    close = VoiceActivity().feed(quiet + burst + quiet + burst + quiet * 3)
    apart = VoiceActivity().feed(quiet + burst + quiet * 3 + burst + quiet * 3)
    assert (len(close), len(apart)) == (1, 2)
    assert VoiceActivity().feed(quiet + click + quiet * 3) == []
    tail = VoiceActivity()
    assert tail.feed(quiet + burst) == [] and len(tail.flush()) == 1


def test_phrases_are_checked(sphinx: Any) -> None:
    """Unknown words, numbers, empty lists and non-English requests are refused, clearly."""
    from speechbandit.adapters.stt import SphinxRecognizer

    with pytest.raises(InvalidArgumentError, match="no word 'zorblax'"):
        SphinxRecognizer(["where is the zorblax"])
    with pytest.raises(InvalidArgumentError, match="spell out the numbers"):
        SphinxRecognizer(["the 2nd floor"])
    with pytest.raises(InvalidArgumentError, match="empty"):
        SphinxRecognizer([])
    with pytest.raises(InvalidArgumentError, match="not one string"):
        SphinxRecognizer("hello")  # type: ignore[arg-type]
    silence = Audio.from_pcm(bytes(3200), sample_rate=16000)
    with pytest.raises(RecognitionRejectedError, match="English only"):
        sphinx.transcribe(silence, language="ja")
    with pytest.raises(InvalidArgumentError, match="Audio"):
        sphinx.transcribe(b"RIFF")
    phrases = expected_phrases(SOTA_PERSONA)
    assert "where is the bookshop" in phrases and "good morning" in phrases
    assert len(phrases) == len(set(phrases))


# -- Google Cloud Speech-to-Text, the real client against a loopback gRPC server ----------


class _SpeechService:
    """Enough of google.cloud.speech.v1.Speech/Recognize, recording every request."""

    def __init__(self) -> None:
        grpc = pytest.importorskip("grpc")
        self.speech = pytest.importorskip("google.cloud.speech_v1")
        self.requests: list[Any] = []
        self.faults: list[Any] = []
        handler = grpc.method_handlers_generic_handler(
            "google.cloud.speech.v1.Speech",
            {
                "Recognize": grpc.unary_unary_rpc_method_handler(
                    self.recognize,
                    request_deserializer=self.speech.RecognizeRequest.deserialize,
                    response_serializer=self.speech.RecognizeResponse.serialize,
                )
            },
        )
        self.server = grpc.server(futures.ThreadPoolExecutor(max_workers=2))
        self.server.add_generic_rpc_handlers((handler,))
        self.port = self.server.add_insecure_port("127.0.0.1:0")
        self.server.start()

    def recognize(self, request: Any, context: Any) -> Any:
        self.requests.append(request)
        if self.faults:
            code, message = self.faults.pop(0)
            context.abort(code, message)
        seconds = len(request.audio.content) / 2 / request.config.sample_rate_hertz
        text = "トイレはどこですか" if request.config.language_code == "ja-JP" else "where is it"
        alternative = self.speech.SpeechRecognitionAlternative(
            transcript=f"{text} ({seconds:.1f} s)", confidence=0.9
        )
        return self.speech.RecognizeResponse(
            results=[self.speech.SpeechRecognitionResult(alternatives=[alternative])]
        )


@pytest.fixture
def speech_service() -> Iterator[_SpeechService]:
    service = _SpeechService()
    yield service
    service.server.stop(None)


def test_google_recognizer_sends_linear16_and_reads_the_transcript(
    speech_service: _SpeechService,
) -> None:
    """The real SpeechClient over gRPC on loopback: config, audio and transcript."""
    import grpc

    from speechbandit.adapters.stt import GoogleRecognizer

    one_second = Audio.from_pcm(bytes(2 * 22050), sample_rate=22050)
    with GoogleRecognizer(endpoint=f"127.0.0.1:{speech_service.port}") as google:
        assert google.transcribe(one_second, language="ja") == "トイレはどこですか (1.0 s)"
        assert google.transcribe(one_second, language="en-GB").startswith("where is it")
        config = speech_service.requests[0].config
        assert (config.language_code, config.sample_rate_hertz) == ("ja-JP", 16000)
        assert config.encoding == speech_service.speech.RecognitionConfig.AudioEncoding.LINEAR16
        assert speech_service.requests[1].config.language_code == "en-GB"
        speech_service.faults.append((grpc.StatusCode.UNAVAILABLE, "down"))
        with pytest.raises(RecognizerUnavailableError):
            google.transcribe(one_second)
        speech_service.faults.append((grpc.StatusCode.INVALID_ARGUMENT, "bad language"))
        with pytest.raises(RecognitionRejectedError, match="bad language"):
            google.transcribe(one_second)
        with pytest.raises(InvalidArgumentError, match="language tag"):
            google.transcribe(one_second, language="Japanese")
    with pytest.raises(RecognizerClosedError):
        google.transcribe(one_second)
    google.close()


# -- OpenAI's transcriptions, the real client against a loopback HTTP server --------------


class _TranscriptionServer:
    """POST /v1/audio/transcriptions: reads the multipart form, answers JSON."""

    def __init__(self) -> None:
        self.forms: list[dict[str, Any]] = []
        self.statuses: list[int] = []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_POST(self) -> None:  # noqa: N802 - http.server's name
                body = self.rfile.read(int(self.headers["Content-Length"]))
                head = f"Content-Type: {self.headers['Content-Type']}\r\n\r\n".encode()
                message = email.parser.BytesParser(policy=email.policy.HTTP).parsebytes(head + body)
                form = {
                    part.get_param("name", header="content-disposition"): part.get_content()
                    for part in message.iter_parts()
                }
                owner.forms.append({"path": self.path, **form})
                status = owner.statuses.pop(0) if owner.statuses else 200
                audio = Audio.from_wav(bytes(form["file"]))
                reply = (
                    {"text": f" heard {audio.duration:.1f} s in {form['language']} "}
                    if status == 200
                    else {"error": {"message": "injected", "type": "test"}}
                )
                data = json.dumps(reply).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, format: str, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.base_url = f"http://127.0.0.1:{self.server.server_port}/v1"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


def test_openai_recognizer_posts_the_wav_and_reads_the_text() -> None:
    """The real openai client, base_url on loopback: model, language, file; errors mapped."""
    pytest.importorskip("openai")
    from speechbandit.adapters.stt import OpenAIRecognizer

    server = _TranscriptionServer()
    half = Audio.from_pcm(bytes(16000), sample_rate=16000)
    try:
        with OpenAIRecognizer(
            "whisper-1", base_url=server.base_url, api_key="test", max_retries=0
        ) as whisper:
            assert whisper.transcribe(half, language="ja-JP") == "heard 0.5 s in ja"
            form = server.forms[0]
            assert form["path"] == "/v1/audio/transcriptions"
            assert form["model"] == "whisper-1"
            server.statuses.append(401)
            with pytest.raises(RecognizerAuthError):
                whisper.transcribe(half)
            server.statuses.append(500)
            with pytest.raises(RecognizerUnavailableError):
                whisper.transcribe(half)
            server.statuses.append(400)
            with pytest.raises(RecognitionRejectedError):
                whisper.transcribe(half)
        with pytest.raises(RecognizerClosedError):
            whisper.transcribe(half)
    finally:
        server.close()


def test_the_recognizers_failures_are_adapter_errors_and_skip_the_utterance() -> None:
    """A failing recognizer: the listener logs, counts and goes on to the end of the file."""

    class Down:
        def transcribe(self, audio: Audio, *, language: str = "en") -> str:
            raise RecognizerUnavailableError("down")

        def close(self) -> None:
            pass

    rng = np.random.default_rng(2)
    burst = rng.normal(0, 6000, 8000).astype("<i2").tobytes()
    wav = Audio.from_pcm(bytes(16000) + burst + bytes(48000), sample_rate=16000)
    listener = MicrophoneListener(Down(), source=wav)
    assert listener.listen(1.0) == EndOfInput()
    assert listener.failures == 1
    assert issubclass(RecognizerUnavailableError, AdapterError)
    with pytest.raises(InvalidArgumentError, match="transcribe"):
        MicrophoneListener(object(), source=wav)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="vad"):
        MicrophoneListener(Down(), source=wav, vad="loud")
