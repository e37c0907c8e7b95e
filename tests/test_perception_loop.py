"""The hands-free loop: robot.toml's [camera] and [microphone], run and demo from a video."""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("cv2")
pytest.importorskip("skimage")

from speechbandit.cli import main  # noqa: E402
from speechbandit.ledger import interactions  # noqa: E402
from speechbandit.robot.config import ConfigError, parse_config  # noqa: E402

from .scenes import small_frames, write_video  # noqa: E402


@pytest.fixture(scope="module")
def frames() -> dict[str, Any]:
    return small_frames()


def test_demo_camera_drives_the_demo_from_a_video(
    tmp_path: Path, frames: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    """`speechbandit demo --camera VIDEO`: one visitor per visit, its group and crowd logged."""
    video = tmp_path / "mall.avi"
    write_video(video, frames, "eee" + "g" * 5 + "e" * 11 + "v" * 5 + "e" * 11)
    out = tmp_path / "demo"
    status = main(
        [
            "demo",
            "--camera",
            str(video),
            "--context",
            "--out",
            str(out),
            "--audio",
            "0",
            "--no-report",
            "--pulls-per-arm",
            "0",
        ]
    )
    shown = capsys.readouterr().out
    assert status == 0
    assert shown.startswith("2 simulated visitors")
    rows = interactions(out / "ledger.db")
    assert [(row["group"], row["crowd"]) for row in rows] == [("group", "no"), ("single", "no")]


def test_demo_camera_refuses_a_missing_video_before_writing(tmp_path: Path) -> None:
    """A missing video is an AdapterError (component camera), and no demo folder is made."""
    from speechbandit.demo import run_demo
    from speechbandit.errors import AdapterError

    with pytest.raises(AdapterError, match="no video file"):
        run_demo(tmp_path / "out", camera=tmp_path / "none.avi", report=False)
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(shutil.which("espeak-ng") is None, reason="no espeak-ng")
def test_run_with_a_camera_and_a_microphone_serves_hands_free(
    tmp_path: Path, frames: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    """`speechbandit run` with [camera] and [microphone] (recordings): no typing at all."""
    pytest.importorskip("pocketsphinx")
    from speechbandit.adapters.espeak import EspeakTTS
    from speechbandit.adapters.speech import Audio
    from speechbandit.adapters.stt import pcm16

    write_video(tmp_path / "visit.avi", frames, "ee" + "v" * 20 + "e" * 12)
    voice = EspeakTTS("en-us")
    pause = bytes(2 * 24000)
    spoken = [pcm16(voice.synthesize(t)) for t in ("Where is the bookshop?", "Thank you")]
    wav = Audio.from_pcm(pause + spoken[0] + pause + spoken[1] + pause, sample_rate=16000)
    (tmp_path / "visitor.wav").write_bytes(wav.wav)
    (tmp_path / "robot.toml").write_text(
        '[store]\npath = "robot.db"\nlearn_from = "R_c"\n'
        '[speech]\nengine = "none"\n'
        "[rewards]\nrating = false\n"
        '[camera]\nsource = "visit.avi"\n'
        '[microphone]\nrecognizer = "sphinx"\nsource = "visitor.wav"\n',
        encoding="utf-8",
    )
    status = main(["run", "--config", str(tmp_path / "robot.toml")])
    shown = capsys.readouterr().out
    assert status == 0, shown
    assert "= listening hands-free" in shown
    assert "served 1 encounter" in shown
    rows = interactions(tmp_path / "robot.db")
    assert len(rows) == 1 and rows[0]["R_c"] == 1  # "thank you" closed the talk
    assert (rows[0]["group"], rows[0]["crowd"]) == ("single", "no")


def _config(tmp_path: Path, **tables: Any) -> Any:
    return parse_config(
        {"store": {"path": "r.db"}, "speech": {"engine": "none"}, **tables}, base=tmp_path
    )


def test_the_camera_and_microphone_tables_are_checked(tmp_path: Path) -> None:
    """Bad sources, distances, recognizers and languages name the table and the key."""
    (tmp_path / "v.avi").write_bytes(b"")
    ok = _config(tmp_path, camera={"source": "v.avi", "near": 1.0})
    assert ok.camera is not None and ok.camera["near"] == 1.0 and ok.microphone is None
    assert _config(tmp_path, camera={"source": 0}).camera["source"] == 0
    cases = [
        ({"camera": {"source": "missing.avi"}}, r"\[camera\] source: no such file"),
        ({"camera": {"source": -1}}, r"\[camera\] source: a camera index must be >= 0"),
        ({"camera": {"near": 3.0, "far": 2.0}}, r"\[camera\] far: must be greater"),
        ({"camera": {"zoom": 2}}, r"\[camera\] zoom: unknown key"),
        ({"microphone": {"recognizer": "ears"}}, r"\[microphone\] recognizer: must be one of"),
        (
            {"microphone": {"source": "v.avi", "language": "ja"}},
            r"\[microphone\] language: sphinx hears English only",
        ),
        (
            {"microphone": {"source": "v.avi", "base_url": "http://x"}},
            r"\[microphone\] base_url: is an option of recognizer = \"openai\"",
        ),
    ]
    for tables, message in cases:
        with pytest.raises(ConfigError, match=message):
            _config(tmp_path, **tables)


def test_japanese_speaks_with_open_jtalk_and_espeak_given_kanji_is_warned(
    tmp_path: Path,
) -> None:
    """language = "ja": Open JTalk by default when installed; espeak-ng on kanji warns."""
    pytest.importorskip("pyopenjtalk")
    japanese = {"preset": "sota", "language": "ja"}
    default = parse_config({"store": {"path": "r.db"}, "persona": japanese}, base=tmp_path)
    assert default.speech_engine == "openjtalk"
    if shutil.which("espeak-ng") is not None:
        with pytest.warns(UserWarning, match=r"Chinese letter.*extra 'ja'"):
            parse_config(
                {"store": {"path": "r.db"}, "speech": {"engine": "espeak"}, "persona": japanese},
                base=tmp_path,
            )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        english = parse_config({"store": {"path": "r.db"}}, base=tmp_path)
    assert english.speech_engine == "espeak"
    with default.open() as deployment:
        assert type(deployment.synthesizer).__name__ == "OpenJTalkTTS"
