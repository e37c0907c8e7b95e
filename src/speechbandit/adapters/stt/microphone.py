"""MicrophoneListener: a microphone (or a WAV file) cut into utterances and recognised.

Voice-activity detection decides, for every 30 ms of audio, whether someone
speaks: by its energy (above ``threshold`` dBFS; the default) or by WebRTC's
VAD (``vad="webrtc"``, extra ``audio``). An utterance starts at the first
voiced frame (with 0.2 s before it) and ends after ``pause`` seconds without
one (0.8 s); utterances shorter than ``min_speech`` seconds of voice are
noise, longer than ``max_seconds`` are cut. Each one goes to the recognizer,
and a non-empty transcript becomes one :class:`~speechbandit.robot.Utterance`.

A WAV ``source`` plays as fast as it is recognised and ends with
:class:`~speechbandit.robot.EndOfInput`; no source means the live
microphone, through ``sounddevice`` (extra ``audio``), recognised in a
thread of its own. The audio is dropped once recognised.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import queue
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np

from ..._extras import require
from ...checks import number
from ...closable import Closable
from ...errors import InvalidArgumentError
from ...robot.listener import EndOfInput, Event, Utterance
from ..speech import Audio
from .recognizer import RecognitionError, Recognizer, check_language, pcm16

__all__ = ["SAMPLE_RATE", "MicrophoneListener", "VoiceActivity"]

logger = logging.getLogger("speechbandit.adapters.stt")

#: The rate audio is cut and recognised at, in hertz.
SAMPLE_RATE: Final = 16000
_FRAME: Final = 480  # 30 ms at 16 kHz, a frame WebRTC's VAD takes
_FRAME_SECONDS: Final = _FRAME / SAMPLE_RATE
_PRE_ROLL: Final = 0.2

_SECONDS = number(low=0.0, low_open=True, high=600.0)


class VoiceActivity:
    """Cuts 16 kHz 16-bit PCM into utterances: feed it audio, it returns what ended.

    Parameters
    ----------
    pause, min_speech, max_seconds : float
        Seconds: the silence that ends an utterance, the voice an utterance
        needs, the longest one.
    vad : {"energy", "webrtc"}
    threshold : float
        dBFS above which a frame is voiced (``vad="energy"``).
    aggressiveness : int
        0 (least) to 3 (most) eager to call a frame silence (``vad="webrtc"``).

    Examples
    --------
    >>> import numpy as np
    >>> voice = VoiceActivity()
    >>> tone = (8000 * np.sin(np.arange(16000) * 0.2)).astype("<i2").tobytes()
    >>> silence = bytes(2 * 16000)
    >>> [round(len(u) / 32000, 1) for u in voice.feed(silence + tone + silence)]
    [2.0]
    """

    def __init__(
        self,
        *,
        pause: float = 0.8,
        min_speech: float = 0.2,
        max_seconds: float = 15.0,
        vad: str = "energy",
        threshold: float = -40.0,
        aggressiveness: int = 2,
    ) -> None:
        self.pause = float(_SECONDS("pause", pause))
        self.min_speech = float(number(low=0.0, high=600.0)("min_speech", min_speech))
        self.max_seconds = float(_SECONDS("max_seconds", max_seconds))
        if vad not in ("energy", "webrtc"):
            raise InvalidArgumentError(f"vad must be 'energy' or 'webrtc', got {vad!r}")
        self.vad = vad
        self.threshold = float(number(low=-120.0, high=0.0)("threshold", threshold))
        self.aggressiveness = int(
            number(integer=True, low=0, high=3)("aggressiveness", aggressiveness)
        )
        self._webrtc: Any = None
        if vad == "webrtc":
            self._webrtc = require("webrtcvad", "audio").Vad(self.aggressiveness)
        self._level = 32768.0 * 10 ** (self.threshold / 20)
        self._buffer = b""
        self._pre: collections.deque[bytes] = collections.deque(
            maxlen=max(1, round(_PRE_ROLL / _FRAME_SECONDS))
        )
        self._speech: list[bytes] = []
        self._voiced = 0
        self._quiet = 0

    def voiced(self, frame: bytes) -> bool:
        """Whether one 30 ms frame holds a voice."""
        if self._webrtc is not None:
            return bool(self._webrtc.is_speech(frame, SAMPLE_RATE))
        samples = np.frombuffer(frame, dtype="<i2").astype(np.float64)
        return bool(math.sqrt(float(np.mean(samples * samples))) > self._level)

    def _end(self) -> bytes | None:
        speech, voiced = self._speech, self._voiced
        self._speech, self._voiced, self._quiet = [], 0, 0
        if voiced * _FRAME_SECONDS < self.min_speech:
            return None
        return b"".join(speech)

    def feed(self, pcm: bytes) -> list[bytes]:
        """Take more audio; returns the utterances that ended in it."""
        self._buffer += pcm
        size = 2 * _FRAME
        ended: list[bytes] = []
        while len(self._buffer) >= size:
            frame, self._buffer = self._buffer[:size], self._buffer[size:]
            voiced = self.voiced(frame)
            if not self._speech:
                if voiced:
                    self._speech = [*self._pre, frame]
                    self._pre.clear()
                    self._voiced, self._quiet = 1, 0
                else:
                    self._pre.append(frame)
                continue
            self._speech.append(frame)
            if voiced:
                self._voiced += 1
                self._quiet = 0
            else:
                self._quiet += 1
            seconds = len(self._speech) * _FRAME_SECONDS
            if self._quiet * _FRAME_SECONDS >= self.pause or seconds >= self.max_seconds:
                utterance = self._end()
                if utterance is not None:
                    ended.append(utterance)
        return ended

    def flush(self) -> list[bytes]:
        """The utterance under way at the end of the audio, if any."""
        self._buffer = b""
        if not self._speech:
            return []
        utterance = self._end()
        return [] if utterance is None else [utterance]


def _wav_frames(source: str | os.PathLike[str] | Audio) -> Iterator[bytes]:
    if isinstance(source, Audio):
        audio = source
    else:
        path = Path(source)
        try:
            audio = Audio.from_wav(path.read_bytes())
        except OSError as exc:
            raise InvalidArgumentError(f"cannot read the WAV file {str(path)!r}: {exc}") from None
    pcm = pcm16(audio, SAMPLE_RATE)
    chunk = 2 * SAMPLE_RATE // 10  # 100 ms at a time
    for start in range(0, len(pcm), chunk):
        yield pcm[start : start + chunk]


class MicrophoneListener(Closable):
    """A :class:`~speechbandit.robot.Listener` of what visitors say: VAD, then a recognizer.

    Parameters
    ----------
    recognizer : Recognizer
        ``SphinxRecognizer``, ``GoogleRecognizer``, ``OpenAIRecognizer``...
    source : path or Audio, optional
        A WAV file to listen to instead of the microphone.
    language : str
        What the visitors speak (``"en"``, ``"ja"``), passed to the recognizer.
    pause, min_speech, max_seconds, vad, threshold, aggressiveness
        :class:`VoiceActivity`'s.
    device : int or str, optional
        The sounddevice input device (None: the default microphone).

    Examples
    --------
    >>> from speechbandit.adapters.speech import Audio
    >>> class Heard:
    ...     def transcribe(self, audio, *, language="en"):
    ...         return f"{audio.duration:.1f} s"
    ...     def close(self):
    ...         pass
    >>> import numpy as np
    >>> tone = (8000 * np.sin(np.arange(8000) * 0.2)).astype("<i2").tobytes()
    >>> wav = Audio.from_pcm(bytes(16000) + tone + bytes(32000), sample_rate=16000)
    >>> listener = MicrophoneListener(Heard(), source=wav)
    >>> listener.listen(1.0), listener.listen(1.0)
    (Utterance(text='1.6 s'), EndOfInput())
    """

    def __init__(
        self,
        recognizer: Recognizer,
        *,
        source: str | os.PathLike[str] | Audio | None = None,
        language: str = "en",
        pause: float = 0.8,
        min_speech: float = 0.2,
        max_seconds: float = 15.0,
        vad: str = "energy",
        threshold: float = -40.0,
        aggressiveness: int = 2,
        device: int | str | None = None,
    ) -> None:
        if not callable(getattr(recognizer, "transcribe", None)):
            raise InvalidArgumentError(f"'recognizer' must have transcribe(), got {recognizer!r}")
        self.recognizer = recognizer
        self.language = check_language(language)
        self.voice = VoiceActivity(
            pause=pause,
            min_speech=min_speech,
            max_seconds=max_seconds,
            vad=vad,
            threshold=threshold,
            aggressiveness=aggressiveness,
        )
        #: Utterances the recognizer failed on (each logged).
        self.failures = 0
        #: Whether it listens to the live microphone (False: a recording).
        self.live = source is None
        self._closed = False
        self._ended = False
        self._ready: collections.deque[Utterance] = collections.deque()
        self._stream: Any = None
        self._heard: queue.Queue[Utterance | None] = queue.Queue()
        if source is not None:
            self._chunks: Iterator[bytes] | None = _wav_frames(source)
        else:
            self._chunks = None
            self._start_microphone(device)

    def __repr__(self) -> str:
        where = "a file" if self._chunks is not None else "the microphone"
        return f"MicrophoneListener({self.recognizer!r}, {where})"

    def _recognise(self, pcm: bytes) -> Utterance | None:
        audio = Audio.from_pcm(pcm, sample_rate=SAMPLE_RATE)
        try:
            text = self.recognizer.transcribe(audio, language=self.language)
        except RecognitionError as exc:
            self.failures += 1
            logger.warning("speech recognition failed: %s", exc)
            return None
        text = text.strip() if isinstance(text, str) else ""
        return Utterance(text) if text else None

    # -- the live microphone ------------------------------------------------------

    def _start_microphone(self, device: int | str | None) -> None:
        sounddevice = require("sounddevice", "audio")
        frames: queue.Queue[bytes | None] = queue.Queue()

        def captured(data: Any, count: int, timing: Any, status: Any) -> None:
            frames.put(bytes(data))

        try:
            self._stream = sounddevice.RawInputStream(
                samplerate=SAMPLE_RATE,
                channels=1,
                dtype="int16",
                blocksize=_FRAME,
                device=device,
                callback=captured,
            )
            self._stream.start()
        except Exception as exc:  # PortAudio's errors: no device, busy, no permission
            raise RecognitionError(f"cannot open the microphone: {exc}") from exc
        self._frames = frames
        self._worker = threading.Thread(target=self._work, name="microphone", daemon=True)
        self._worker.start()

    def _work(self) -> None:
        while not self._closed:
            try:
                chunk = self._frames.get(timeout=0.2)
            except queue.Empty:
                continue
            if chunk is None:
                break
            for pcm in self.voice.feed(chunk):
                heard = self._recognise(pcm)
                if heard is not None:
                    self._heard.put(heard)

    # -- the Listener -------------------------------------------------------------

    def listen(self, timeout: float | None) -> Event | None:
        """The next utterance; None if none came within ``timeout`` (the microphone only)."""
        if self._closed or self._ended:
            return EndOfInput()
        if self._chunks is None:
            try:
                return self._heard.get(timeout=timeout)
            except queue.Empty:
                return None
        while not self._ready:
            chunk = next(self._chunks, None)
            pieces = self.voice.flush() if chunk is None else self.voice.feed(chunk)
            for pcm in pieces:
                heard = self._recognise(pcm)
                if heard is not None:
                    self._ready.append(heard)
            if chunk is None and not self._ready:
                self._ended = True
                return EndOfInput()
        return self._ready.popleft()

    def close(self) -> None:
        """Stop the microphone (the recognizer stays open: it is the caller's); idempotent."""
        if self._closed:
            return
        self._closed = True
        if self._stream is not None:
            try:
                self._stream.stop()
                self._stream.close()
            finally:
                self._frames.put(None)
                self._worker.join(timeout=2.0)
