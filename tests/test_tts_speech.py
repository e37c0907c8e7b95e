"""Speaking rates, Audio values and rate validation shared by every synthesizer."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, NamedArm, SpeechArm
from speechbandit.adapters.google_tts import prosody_ssml
from speechbandit.adapters.speech import (
    MAX_SPEAKING_RATE,
    MIN_SPEAKING_RATE,
    Audio,
    SpeakingRates,
    check_speaking_rate,
    check_speech_text,
)
from speechbandit.errors import InvalidDataError, UnknownNameError


def test_default_rates_are_the_study_multipliers() -> None:
    """SpeakingRates() maps slow/normal/fast to 0.80/1.20/1.60, for every paper arm."""
    rates = SpeakingRates()
    assert dict(rates) == {"slow": 0.80, "normal": 1.20, "fast": 1.60}
    assert [rates.for_arm(arm) for arm in SPEECH_ARMS] == [0.8, 0.8, 1.2, 1.2, 1.6, 1.6]
    assert rates == SpeakingRates({"slow": 0.8, "normal": 1.2, "fast": 1.6})
    assert hash(rates) == hash(SpeakingRates())
    assert "slow" in rates and "slower" not in rates and rates.get("slower") is None


def test_rates_are_configurable_and_copied() -> None:
    """A custom mapping is used as given, and later changes to it do not leak in."""
    custom = {"slower": 0.5, "slow": 0.9}
    rates = SpeakingRates(custom)
    custom["slow"] = 3.0
    assert rates.for_arm(SpeechArm("slower", "concise")) == 0.5
    assert rates["slow"] == 0.9 and len(rates) == 2 and list(rates) == ["slower", "slow"]


@pytest.mark.parametrize(
    "bad",
    [{"slow": 0.24}, {"slow": 2.01}, {"slow": math.nan}, {"slow": math.inf}, {"slow": "1"}],
)
def test_out_of_range_multipliers_are_refused(bad: dict[str, float]) -> None:
    """Multipliers outside Google's [0.25, 2.0], or not numbers, raise naming the level."""
    with pytest.raises(InvalidArgumentError, match="'slow'"):
        SpeakingRates(bad)


@pytest.mark.parametrize("bad", [{}, {"": 1.0}, {3: 1.0}, [("slow", 1.0)]])
def test_malformed_rate_tables_are_refused(bad: object) -> None:
    """An empty table, a blank or non-string level, or a non-mapping raises."""
    with pytest.raises(InvalidArgumentError):
        SpeakingRates(bad)  # type: ignore[arg-type]


def test_unknown_rate_levels_name_the_known_ones() -> None:
    """An arm whose rate has no multiplier, or an arm without a rate, raises UnknownNameError."""
    with pytest.raises(UnknownNameError, match="slow, normal, fast"):
        SpeakingRates().for_arm(SpeechArm("slower", "concise"))
    with pytest.raises(UnknownNameError, match="not a SpeechArm"):
        SpeakingRates().for_arm(NamedArm("greeting"))
    with pytest.raises(UnknownNameError):
        SpeakingRates()[None]  # type: ignore[index]


@given(st.floats(allow_nan=True, allow_infinity=True))
def test_check_speaking_rate_accepts_exactly_the_documented_range(value: float) -> None:
    """check_speaking_rate returns values in [0.25, 2.0] unchanged and refuses all others."""
    if MIN_SPEAKING_RATE <= value <= MAX_SPEAKING_RATE:
        assert check_speaking_rate(value) == value
    else:
        with pytest.raises(InvalidArgumentError):
            check_speaking_rate(value)


def test_check_text_refuses_nothing_to_say() -> None:
    """Empty, blank, non-string or NUL-containing text is refused."""
    assert check_speech_text("hi") == "hi"
    for bad in ("", "  \n", None, b"hi", "a\x00b"):
        with pytest.raises(InvalidArgumentError):
            check_speech_text(bad)


@given(st.integers(8000, 48000), st.integers(0, 4000))
def test_audio_duration_comes_from_the_wav_header(rate: int, frames: int) -> None:
    """Audio.from_pcm writes a header from which from_wav reads the same rate and duration."""
    audio = Audio.from_pcm(b"\x01\x00" * frames, sample_rate=rate)
    assert audio.sample_rate == rate
    assert audio.duration == pytest.approx(frames / rate)
    assert Audio.from_wav(audio.wav) == audio


def test_audio_refuses_what_is_not_wav() -> None:
    """Bytes without a RIFF header, odd PCM lengths and bad sample rates raise InvalidDataError."""
    with pytest.raises(InvalidDataError, match="not a PCM WAV"):
        Audio.from_wav(b"ID3\x00not a wav")
    with pytest.raises(InvalidDataError, match="bytes"):
        Audio.from_wav("RIFF")  # type: ignore[arg-type]
    with pytest.raises(InvalidDataError, match="whole number"):
        Audio.from_pcm(b"\x00\x00\x00", sample_rate=16000)
    with pytest.raises(InvalidDataError, match="sample_rate"):
        Audio.from_pcm(b"", sample_rate=0)
    good = Audio.from_pcm(b"", sample_rate=8000)
    assert "bytes>" in repr(good)
    for wav, rate, duration in (
        (b"ID3", 8000, 0.0),
        (good.wav, 0, 0.0),
        (good.wav, True, 0.0),
        (good.wav, 8000, -1.0),
        (good.wav, 8000, math.nan),
    ):
        with pytest.raises(InvalidDataError):
            Audio(wav, rate, duration)


@given(
    st.text(st.characters(codec="utf-8", exclude_categories=["Cc", "Cs"]), min_size=1),
    st.floats(MIN_SPEAKING_RATE, MAX_SPEAKING_RATE),
)
def test_prosody_ssml_is_well_formed_and_keeps_the_text(text: str, rate: float) -> None:
    """Any speakable text becomes well-formed SSML whose prosody holds it unchanged at the rate."""
    if not text.strip():
        return
    root = ET.fromstring(prosody_ssml(text, rate))
    (prosody,) = list(root)
    assert root.tag == "speak" and prosody.tag == "prosody"
    assert prosody.text == text
    assert float(prosody.attrib["rate"].rstrip("%")) == pytest.approx(rate * 100, rel=1e-5)


def test_prosody_ssml_refuses_what_xml_cannot_carry() -> None:
    """Control characters XML forbids raise InvalidArgumentError naming the character."""
    with pytest.raises(InvalidArgumentError, match="control character"):
        prosody_ssml("exit\x07 left", 1.0)
    with pytest.raises(InvalidArgumentError):
        prosody_ssml("exit", 0.1)
