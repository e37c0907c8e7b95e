"""A missing extra of perception or speech is a MissingExtraError that names the extra."""

from __future__ import annotations

import sys

import pytest

from speechbandit import MissingExtraError
from speechbandit.adapters.speech import Audio


def test_the_camera_extra_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    """No OpenCV: the detector and the listener say to install the extra 'camera'."""
    from speechbandit.perception import CameraListener, PeopleDetector

    monkeypatch.setitem(sys.modules, "cv2", None)
    with pytest.raises(MissingExtraError, match=r"extra 'camera'"):
        PeopleDetector()
    with pytest.raises(MissingExtraError, match=r"extra 'camera'"):
        CameraListener(__file__)


def test_the_speech_extras_are_named(monkeypatch: pytest.MonkeyPatch) -> None:
    """No pocketsphinx, pyopenjtalk, sounddevice or webrtcvad: each names its extra."""
    from speechbandit.adapters.openjtalk import OpenJTalkTTS, synthesizer
    from speechbandit.adapters.stt import MicrophoneListener, SphinxRecognizer, VoiceActivity

    for module in ("pocketsphinx", "pyopenjtalk", "sounddevice", "webrtcvad"):
        monkeypatch.setitem(sys.modules, module, None)
    monkeypatch.setattr(synthesizer, "_MODULE", [])
    with pytest.raises(MissingExtraError, match=r"extra 'sphinx'"):
        SphinxRecognizer()
    with pytest.raises(MissingExtraError, match=r"extra 'ja'"):
        OpenJTalkTTS()
    with pytest.raises(MissingExtraError, match=r"extra 'audio'"):
        VoiceActivity(vad="webrtc")

    class Nothing:
        def transcribe(self, audio: Audio, *, language: str = "en") -> str:
            return ""

        def close(self) -> None:
            pass

    with pytest.raises(MissingExtraError, match=r"extra 'audio'"):
        MicrophoneListener(Nothing())  # the live microphone
