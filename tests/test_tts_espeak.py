"""EspeakTTS against the real espeak-ng (and sox) binaries."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from speechbandit import InvalidArgumentError
from speechbandit.adapters.espeak import EspeakTTS
from speechbandit.adapters.speech import SpeakingRates, Synthesizer
from speechbandit.errors import (
    ClosedError,
    RequestRejectedError,
    UnavailableError,
)

pytestmark = pytest.mark.skipif(
    shutil.which("espeak-ng") is None and not os.environ.get("CI"),
    reason="espeak-ng is not installed (CI installs it, and there this test must run)",
)

SENTENCE = (
    "The shoe shop is on the second floor, next to the escalator, and the toilets "
    "are just behind the information desk, on your left as you face the main exit."
)


def test_durations_follow_the_study_rates() -> None:
    """Slow, normal, fast durations fall in order, ratios within 15% of the multipliers'."""
    rates = SpeakingRates()
    with EspeakTTS() as tts:
        assert isinstance(tts, Synthesizer)
        audio = {level: tts.synthesize(SENTENCE, speaking_rate=rates[level]) for level in rates}
    slow, normal, fast = (audio[level].duration for level in ("slow", "normal", "fast"))
    assert slow > normal > fast > 1.0
    for longer, shorter, a, b in (
        (slow, normal, "slow", "normal"),
        (normal, fast, "normal", "fast"),
    ):
        expected = rates[b] / rates[a]
        assert longer / shorter == pytest.approx(expected, rel=0.15)
    assert all(a.wav[:4] == b"RIFF" and a.sample_rate == 22050 for a in audio.values())


def test_words_per_minute_is_175_times_the_multiplier() -> None:
    """The -s value is 175 x speaking_rate (or the configured base x speaking_rate)."""
    assert [EspeakTTS().words_per_minute_for(r) for r in (0.8, 1.2, 1.6, 2.0)] == [
        140,
        210,
        280,
        350,
    ]
    assert EspeakTTS(words_per_minute=150).words_per_minute_for(1.2) == 180


@pytest.mark.skipif(shutil.which("sox") is None, reason="sox is not installed")
def test_rates_below_espeaks_floor_are_stretched_with_sox() -> None:
    """Below 80 wpm (espeak-ng's floor) sox stretches the audio to the asked-for rate."""
    tts = EspeakTTS()
    floor = tts.synthesize(SENTENCE, speaking_rate=80 / 175).duration
    quarter = tts.synthesize(SENTENCE, speaking_rate=0.25).duration
    assert quarter / floor == pytest.approx((80 / 175) / 0.25, rel=0.05)


def test_japanese_voice_speaks() -> None:
    """The 'ja' voice turns Japanese kana into audio."""
    audio = EspeakTTS("ja").synthesize("こんにちは、トイレはにかいです。", speaking_rate=1.2)
    assert audio.duration > 0.5


def test_unknown_voice_is_rejected_with_espeaks_message() -> None:
    """A voice espeak-ng does not have raises RequestRejectedError quoting espeak-ng."""
    with pytest.raises(RequestRejectedError, match="voice does not exist"):
        EspeakTTS("xx-nonexistent").synthesize("hello")


def test_missing_binary_names_the_package(tmp_path: Path) -> None:
    """Without espeak-ng (or sox when needed) the error names the package to install."""
    with pytest.raises(UnavailableError, match="apt-get install espeak-ng"):
        EspeakTTS(executable=str(tmp_path / "espeak-ng")).synthesize("hello")
    with pytest.raises(UnavailableError, match="apt-get install sox"):
        EspeakTTS(sox="no-such-sox-binary").synthesize("hello", speaking_rate=0.3)


def test_slow_engine_times_out(tmp_path: Path) -> None:
    """An engine that hangs past timeout raises UnavailableError."""
    script = tmp_path / "espeak-ng"
    script.write_text("#!/bin/sh\nexec sleep 5\n")
    script.chmod(0o755)
    with pytest.raises(UnavailableError, match="within 0.2 s"):
        EspeakTTS(executable=str(script), timeout=0.2).synthesize("hello")


def test_text_that_looks_like_an_option_is_spoken() -> None:
    """Text is sent on stdin, so '-v xx' is spoken, not read as an option."""
    assert EspeakTTS().synthesize("-v xx --help").duration > 0.3


def test_bad_arguments_are_refused() -> None:
    """Bad voices, speeds, timeouts, rates and texts raise before espeak-ng runs."""
    for kwargs in (
        {"voice": "-w /tmp/x"},
        {"voice": "en us"},
        {"voice": ""},
        {"words_per_minute": 500},
        {"words_per_minute": 1.5},
        {"timeout": 0},
        {"timeout": float("nan")},
    ):
        with pytest.raises(InvalidArgumentError):
            EspeakTTS(**kwargs)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        EspeakTTS().synthesize("hello", speaking_rate=2.5)
    with pytest.raises(InvalidArgumentError, match="empty"):
        EspeakTTS().synthesize("")


def test_closed_synthesizer_refuses() -> None:
    """After close() (also via with) synthesize raises ClosedError."""
    with EspeakTTS() as tts:
        pass
    tts.close()
    with pytest.raises(ClosedError):
        tts.synthesize("hello")
