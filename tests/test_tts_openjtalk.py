"""OpenJTalkTTS: Japanese speech offline, at the study's speaking rates."""

from __future__ import annotations

import subprocess
import sys

import pytest

pytest.importorskip("pyopenjtalk")

from speechbandit import InvalidArgumentError  # noqa: E402
from speechbandit.adapters.openjtalk import OpenJTalkTTS, has_kanji  # noqa: E402
from speechbandit.adapters.speech import SynthesizerClosedError  # noqa: E402
from speechbandit.testing import check_synthesizer  # noqa: E402

SENTENCE = "トイレは二階のエスカレーターの横にあります。"
ANSWER = "本屋は二階にあります。左のエスカレーターで上がって、右に曲がってください。"


@pytest.fixture(scope="module")
def tts() -> OpenJTalkTTS:
    return OpenJTalkTTS()


def test_the_slow_rate_lasts_about_twice_the_fast_one(tts: OpenJTalkTTS) -> None:
    """0.8 against 1.6: the same sentence, about twice as long; 1.2 in between."""
    slow, normal, fast = (tts.synthesize(SENTENCE, speaking_rate=r) for r in (0.8, 1.2, 1.6))
    assert 1.8 <= slow.duration / fast.duration <= 2.2
    assert slow.duration > normal.duration > fast.duration
    assert slow.wav[:4] == b"RIFF" and slow.sample_rate == 48000


def test_a_two_sentence_answer_takes_seconds_not_letters(tts: OpenJTalkTTS) -> None:
    """Kanji are read as words: a two-sentence answer lasts a few seconds (espeak-ng: 11 s)."""
    assert has_kanji(ANSWER)
    duration = tts.synthesize(ANSWER, speaking_rate=1.2).duration
    assert 2.0 <= duration <= 8.0


def test_it_keeps_the_synthesizer_laws() -> None:
    """The testing kit's synthesizer laws: speaks, honours rates, refuses, closes."""
    check_synthesizer(OpenJTalkTTS, text=SENTENCE)


def test_bad_settings_and_use_after_close_are_refused() -> None:
    """A pitch beyond two octaves is refused; a closed one says so."""
    with pytest.raises(InvalidArgumentError, match="half_tone"):
        OpenJTalkTTS(half_tone=40)
    closed = OpenJTalkTTS()
    closed.close()
    with pytest.raises(SynthesizerClosedError):
        closed.synthesize(SENTENCE)


@pytest.mark.slow
def test_importing_it_prints_nothing() -> None:
    """pyopenjtalk-plus's notice about ONNX Runtime goes to the log, not the robot's stdout."""
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "from speechbandit.adapters.openjtalk import OpenJTalkTTS\n"
            "OpenJTalkTTS().synthesize('こんにちは')",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert done.stdout == ""
    assert "ONNX" not in done.stderr
