"""EspeakTTS: speech from the espeak-ng command, at a speaking-rate multiplier."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Final

from ...checks import number
from ...closable import Closable
from ...errors import (
    AdapterError,
    ClosedError,
    InvalidArgumentError,
    InvalidDataError,
    RequestRejectedError,
    UnavailableError,
)
from ..speech import Audio, check_speaking_rate, check_speech_text

__all__ = ["DEFAULT_WORDS_PER_MINUTE", "EspeakTTS"]

#: espeak-ng's own default speed; a multiplier of 1.0 speaks at it.
DEFAULT_WORDS_PER_MINUTE: Final = 175
# espeak-ng silently clamps -s below this; slower speech is stretched with sox.
_ESPEAK_MIN_WPM: Final = 80
_ESPEAK_MAX_WPM: Final = 450


_WORDS_PER_MINUTE = number(integer=True, low=40, high=225)
_TIMEOUT = number(low=0, low_open=True, high=86400)


def _check_name(kind: str, value: object) -> str:
    # A leading "-" would be read as an option by the command line.
    if not isinstance(value, str) or not value or value.startswith("-") or value != value.strip():
        raise InvalidArgumentError(
            f"{kind} must be a non-empty name not starting with '-', got {value!r}"
        )
    if any(ch.isspace() for ch in value):
        raise InvalidArgumentError(f"{kind} must not contain whitespace, got {value!r}")
    return value


class EspeakTTS(Closable):
    """A :class:`~speechbandit.adapters.speech.Synthesizer` running espeak-ng.

    Each call runs ``espeak-ng -v VOICE -s WPM -w FILE --stdin`` with
    WPM = ``words_per_minute`` x ``speaking_rate`` and returns the WAV file.
    espeak-ng cannot speak slower than 80 words per minute; slower requests
    are spoken at 80 and stretched with sox (``tempo -s``), so multipliers
    down to 0.25 work when sox is installed.

    Parameters
    ----------
    voice : str, default "en"
        An espeak-ng voice (``espeak-ng --voices`` lists them; ``"ja"`` is Japanese).
    words_per_minute : int, default 175
        The speed of ``speaking_rate=1.0``, in [40, 225] (espeak-ng speaks up to 450).
    executable : str, default "espeak-ng"
        The espeak-ng command, looked up on ``PATH``.
    sox : str, default "sox"
        The sox command, used only below 80 words per minute.
    timeout : float, default 30.0
        Seconds one synthesis may take before it is stopped.

    Examples
    --------
    >>> from speechbandit.adapters.espeak import EspeakTTS
    >>> with EspeakTTS() as tts:
    ...     slow = tts.synthesize("Toilets are on every floor.", speaking_rate=0.8)
    ...     fast = tts.synthesize("Toilets are on every floor.", speaking_rate=1.6)
    >>> slow.duration > fast.duration
    True
    >>> slow.wav[:4]
    b'RIFF'
    """

    def __init__(
        self,
        voice: str = "en",
        *,
        words_per_minute: int = DEFAULT_WORDS_PER_MINUTE,
        executable: str = "espeak-ng",
        sox: str = "sox",
        timeout: float = 30.0,
    ) -> None:
        self.voice = _check_name("voice", voice)
        self.words_per_minute = _WORDS_PER_MINUTE("words_per_minute", words_per_minute)
        self.executable = _check_name("executable", executable)
        self.sox = _check_name("sox", sox)
        self.timeout = _TIMEOUT("timeout", timeout)
        self._closed = False

    def __repr__(self) -> str:
        return f"EspeakTTS(voice={self.voice!r}, words_per_minute={self.words_per_minute})"

    def close(self) -> None:
        """Refuse further synthesis (no process outlives a call, so nothing else to free)."""
        self._closed = True

    def words_per_minute_for(self, speaking_rate: float) -> int:
        """The espeak-ng ``-s`` value for a multiplier: 175 x ``speaking_rate`` by default.

        Examples
        --------
        >>> [EspeakTTS().words_per_minute_for(r) for r in (0.8, 1.2, 1.6)]
        [140, 210, 280]
        """
        return round(self.words_per_minute * check_speaking_rate(speaking_rate))

    def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Audio:
        """Speak ``text`` at ``speaking_rate`` x the voice's normal speed; a WAV :class:`Audio`."""
        if self._closed:
            raise ClosedError("this EspeakTTS is closed", component="synthesizer")
        text = check_speech_text(text)
        wpm = self.words_per_minute_for(speaking_rate)
        espeak = self._find(self.executable, "espeak-ng")
        with tempfile.TemporaryDirectory(prefix="speechbandit-espeak-") as tmp:
            out = Path(tmp) / "speech.wav"
            spoken_wpm = min(max(wpm, _ESPEAK_MIN_WPM), _ESPEAK_MAX_WPM)
            self._run(
                [
                    espeak,
                    "-b",
                    "1",
                    "-v",
                    self.voice,
                    "-s",
                    str(spoken_wpm),
                    "-w",
                    str(out),
                    "--stdin",
                ],
                text.encode("utf-8"),
                "espeak-ng",
            )
            if wpm < _ESPEAK_MIN_WPM:
                sox = self._find(self.sox, "sox")
                stretched = Path(tmp) / "stretched.wav"
                # From the exact rate, not the rounded -s value.
                exact = self.words_per_minute * check_speaking_rate(speaking_rate)
                tempo = f"{exact / _ESPEAK_MIN_WPM:.6f}"
                self._run([sox, str(out), str(stretched), "tempo", "-s", tempo], b"", "sox")
                out = stretched
            try:
                return Audio.from_wav(out.read_bytes())
            except (OSError, InvalidDataError) as exc:
                raise AdapterError(
                    f"espeak-ng wrote no usable WAV file: {exc}", component="synthesizer"
                ) from exc

    @staticmethod
    def _find(command: str, package: str) -> str:
        found = shutil.which(command)
        if found is None:
            raise UnavailableError(
                f"{command!r} is not installed or not on PATH: install the {package} package "
                f"(Debian/Ubuntu: apt-get install {package})",
                component="synthesizer",
            )
        return found

    def _run(self, argv: list[str], stdin: bytes, what: str) -> None:
        try:
            done = subprocess.run(
                argv, input=stdin, capture_output=True, timeout=self.timeout, check=False
            )
        except subprocess.TimeoutExpired as exc:
            raise UnavailableError(
                f"{what} did not finish within {self.timeout:g} s", component="synthesizer"
            ) from exc
        except OSError as exc:
            raise UnavailableError(
                f"cannot run {argv[0]!r}: {exc}", component="synthesizer"
            ) from exc
        message = done.stderr.decode("utf-8", "replace").strip()
        if done.returncode != 0:
            raise RequestRejectedError(
                f"{what} failed (exit status {done.returncode}): {message or 'no message'}",
                component="synthesizer",
            )
        if what == "espeak-ng" and message.startswith("Error"):
            raise RequestRejectedError(f"espeak-ng: {message}", component="synthesizer")
