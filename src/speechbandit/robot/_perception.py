"""robot.toml's ``[camera]`` and ``[microphone]``, and Japanese speech: checked, then opened.

Kept beside config.py so that file only calls in: :func:`perception_tables`
checks the tables, :func:`japanese_speech` picks Open JTalk for Japanese, and
:func:`open_listener` builds the hands-free listener.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path
from typing import Any, Final

from .._extras import install_hint
from ..closable import Closable
from ..errors import InvalidArgumentError
from .listener import Event
from .persona import Persona

__all__ = ["HandsFree", "RECOGNIZERS", "japanese_speech", "open_listener", "perception_tables"]

#: The ``[microphone] recognizer`` values.
RECOGNIZERS: Final = ("sphinx", "google", "openai")
_EXTRA_OF: Final = {
    "sphinx": ("pocketsphinx", "sphinx"),
    "google": ("google.cloud.speech_v1", "google"),
    "openai": ("openai", "openai"),
}


def _installed(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def _needs(r: Any, section: str, key: str, module: str, extra: str) -> None:
    if not _installed(module):
        raise r.fail(
            section, key, f"needs {module}, from the extra {extra!r}: {install_hint(extra)}"
        )


def _texts(persona: Persona, language: str) -> list[str]:
    texts = list(persona.greetings.get(language, {}).values())
    farewell = persona.farewells.get(language)
    if farewell:
        texts.append(farewell)
    base = persona.knowledge.get(language)
    if base is not None:
        texts.append(base.as_text())
    return texts


def japanese_speech(r: Any, speech: dict[str, Any], persona: Persona) -> dict[str, Any]:
    """Open JTalk for a Japanese persona when installed; a warning when espeak-ng gets kanji."""
    from ..adapters.openjtalk import has_kanji, openjtalk_installed

    engine = speech["speech_engine"]
    if not r.has("speech", "engine") and persona.language == "ja" and openjtalk_installed():
        return {**speech, "speech_engine": "openjtalk", "speech_options": {}}
    if engine == "openjtalk":
        _needs(r, "speech", "engine", "pyopenjtalk", "ja")
    if engine == "espeak":
        voice = str(speech["speech_options"].get("voice", ""))
        language = "ja" if voice.startswith("ja") else persona.language
        if any(has_kanji(text) for text in _texts(persona, language)):
            warnings.warn(
                f"{r.name}: [speech] engine: espeak-ng reads every kanji as the words 'Chinese "
                "letter'; speak Japanese with Open JTalk, from the extra 'ja': "
                f'{install_hint("ja")}, then engine = "openjtalk" (the default for '
                'language = "ja" once installed)',
                UserWarning,
                stacklevel=5,
            )
    return speech


def _source(r: Any, section: str, value: object, *, camera: bool) -> int | str:
    if camera and isinstance(value, int) and not isinstance(value, bool):
        if value < 0:
            raise r.fail(section, "source", f"a camera index must be >= 0, got {value}")
        return value
    if not isinstance(value, str) or not value.strip():
        what = "a camera index, a video file or a URL" if camera else "a WAV file"
        raise r.fail(section, "source", f"must be {what}, got {value!r}")
    if camera and "://" in value:
        return value
    path = Path(value).expanduser()
    path = path if path.is_absolute() else r.root / path
    if not (path.exists() if camera else path.is_file()):  # a camera may be /dev/video0
        raise r.fail(section, "source", f"no such file: {str(path)!r}")
    return str(path)


def _camera(r: Any) -> dict[str, Any] | None:
    if "camera" not in r.data:
        return None
    _needs(r, "camera", "", "cv2", "camera")
    seconds: dict[str, Any] = {"low": 0.0, "high": 600.0}
    settings: dict[str, Any] = {
        "source": _source(r, "camera", r.table("camera").get("source", 0), camera=True),
        "near": float(r.number("camera", "near", 1.5, low=0.0, low_open=True, high=100.0)),
        "far": float(r.number("camera", "far", 5.0, low=0.0, low_open=True, high=100.0)),
        "arrive_after": float(r.number("camera", "arrive_after", 0.5, **seconds)),
        "leave_after": float(
            r.number("camera", "leave_after", 2.0, low=0.0, low_open=True, high=600.0)
        ),
        "focal_length": r.number("camera", "focal_length", None, low=0.0, low_open=True, high=1e5),
        "profiles": r.get("camera", "profiles", bool, False),
        "bodies": r.get("camera", "bodies", bool, False),
    }
    if settings["far"] <= settings["near"]:
        raise r.fail("camera", "far", f"must be greater than near ({settings['near']:g})")
    return settings


def _microphone(r: Any, persona: Persona) -> dict[str, Any] | None:
    if "microphone" not in r.data:
        return None
    from ..adapters.stt import check_language

    kind = r.get("microphone", "recognizer", str, "sphinx", choices=RECOGNIZERS)
    _needs(r, "microphone", "recognizer", *_EXTRA_OF[kind])
    language = r.text("microphone", "language", persona.language)
    try:
        check_language(language)
    except InvalidArgumentError as exc:
        raise r.fail("microphone", "language", str(exc)) from None
    if kind == "sphinx" and not str(language).startswith("en"):
        raise r.fail(
            "microphone",
            "language",
            f'sphinx hears English only, not {language!r}: set recognizer = "google" or '
            '"openai" for Japanese',
        )
    source = r.table("microphone").get("source")
    vad = r.get("microphone", "vad", str, "energy", choices=("energy", "webrtc"))
    if source is None:
        _needs(r, "microphone", "source", "sounddevice", "audio")
    if vad == "webrtc":
        _needs(r, "microphone", "vad", "webrtcvad", "audio")
    for key, owner in (
        ("grammar", "sphinx"),
        ("endpoint", "google"),
        ("credentials_file", "google"),
        ("base_url", "openai"),
    ):
        if r.has("microphone", key) and kind != owner:
            raise r.fail("microphone", key, f'is an option of recognizer = "{owner}"')
    device = r.get("microphone", "device", (int, str), None)
    credentials = r.path("microphone", "credentials_file", None)
    return {
        "recognizer": kind,
        "source": None if source is None else _source(r, "microphone", source, camera=False),
        "language": language,
        "pause": float(r.number("microphone", "pause", 0.8, low=0.05, high=10.0)),
        "vad": vad,
        "threshold": float(r.number("microphone", "threshold", -40.0, low=-120.0, high=0.0)),
        "device": device,
        "grammar": r.get("microphone", "grammar", bool, True),
        "model": r.text("microphone", "model", None),
        "base_url": r.text("microphone", "base_url", None),
        "endpoint": r.text("microphone", "endpoint", None),
        "credentials_file": None if credentials is None else str(credentials),
    }


def perception_tables(r: Any, persona: Persona) -> dict[str, Any]:
    """The checked ``[camera]`` and ``[microphone]`` settings (None where a table is absent)."""
    return {"camera": _camera(r), "microphone": _microphone(r, persona)}


class HandsFree(Closable):
    """The hands-free listener and what it owns (the recognizer); closing closes them all."""

    def __init__(self, listener: Any, owned: list[Any]) -> None:
        self.listener = listener
        self._owned = owned
        self._closed = False

    def __repr__(self) -> str:
        return f"HandsFree({self.listener!r})"

    def listen(self, timeout: float | None) -> Event | None:
        """The inner listener's next event."""
        event: Event | None = self.listener.listen(timeout)
        return event

    def close(self) -> None:
        """Close the listener, then the recognizer; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self.listener.close()
        finally:
            for part in self._owned:
                part.close()


def _recognizer(settings: dict[str, Any], persona: Persona) -> Any:
    kind = settings["recognizer"]
    if kind == "sphinx":
        from ..adapters.stt import SphinxRecognizer

        return SphinxRecognizer.for_persona(persona) if settings["grammar"] else SphinxRecognizer()
    if kind == "google":
        from ..adapters.stt import GoogleRecognizer

        return GoogleRecognizer(
            endpoint=settings["endpoint"],
            credentials_file=settings["credentials_file"],
            model=settings["model"],
        )
    from ..adapters.stt import OpenAIRecognizer

    return OpenAIRecognizer(settings["model"] or "whisper-1", base_url=settings["base_url"])


def open_listener(config: Any) -> HandsFree | None:
    """The listener ``[camera]`` and ``[microphone]`` describe (None: neither table)."""
    camera, microphone = config.camera, config.microphone
    if camera is None and microphone is None:
        return None
    owned: list[Any] = []
    speech: Any = None
    try:
        if microphone is not None:
            from ..adapters.stt import MicrophoneListener

            recognizer = _recognizer(microphone, config.persona)
            owned.append(recognizer)
            speech = MicrophoneListener(
                recognizer,
                source=microphone["source"],
                language=microphone["language"],
                pause=microphone["pause"],
                vad=microphone["vad"],
                threshold=microphone["threshold"],
                device=microphone["device"],
            )
        if camera is None:
            return HandsFree(speech, owned)
        from ..perception import CameraListener, PeopleDetector

        detector = PeopleDetector(
            focal_length=camera["focal_length"],
            profiles=camera["profiles"],
            bodies=camera["bodies"],
        )
        listener = CameraListener(
            camera["source"],
            detector=detector,
            speech=speech,
            arrive_after=camera["arrive_after"],
            leave_after=camera["leave_after"],
            near=camera["near"],
            far=camera["far"],
        )
        return HandsFree(listener, owned)
    except BaseException:
        if speech is not None:
            speech.close()
        for part in owned:
            part.close()
        raise
