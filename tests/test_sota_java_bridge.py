"""The Java bridge of docs/sota-protocol.md, run by the JDK, against the emulator and driver."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tty
from collections.abc import Iterator
from pathlib import Path

import pytest

from speechbandit.adapters.sota import GESTURES, SotaEmulator
from speechbandit.adapters.sota.protocol import Frame, FrameDecoder

DOCS = Path(__file__).resolve().parents[1] / "docs" / "sota-protocol.md"
JAVA = shutil.which("java")
pytestmark = pytest.mark.skipif(JAVA is None, reason="needs a JDK (java) on PATH")

#: Requests covering every command and every error code the reference bridge can give.
REQUESTS = [
    Frame(1, "PING"),
    Frame(2, "HELLO", ("2", "test")),
    Frame(3, "HELLO", ("1", "test")),
    Frame(4, "PING"),
    Frame(4, "PING"),  # a resend
    Frame(5, "POSE", ("500", "BODY_Y=300", "HEAD_Y=-123")),
    Frame(6, "POSE", ("500", "HEAD_P=90")),
    Frame(7, "POSE", ("500", "NECK=0")),
    Frame(8, "POSE", ("10001", "HEAD_P=0")),
    Frame(9, "POSE", ("500", "HEAD_P=0", "HEAD_P=1")),
    Frame(10, "LED", ("L=255,128,0",)),
    Frame(11, "LED", ("R=1,2,300",)),
    Frame(12, "LED", ("X=1,2,3",)),
    Frame(13, "MOUTH", ("200",)),
    Frame(14, "MOUTH", ("256",)),
    Frame(15, "GESTURE", GESTURES["wave"].wire_args()),
    Frame(16, "GESTURE", ("Bad", "100:HEAD_P=0")),
    Frame(17, "GESTURE", ("nod", "100:HEAD_P=60")),
    Frame(18, "GESTURE", ("nod",)),
    Frame(19, "PLAY", ("hello.wav",)),
    Frame(20, "PLAY", ("../secret",)),
    Frame(21, "STOP"),
    Frame(22, "STATE"),
    Frame(23, "DANCE"),
    Frame(24, "PING", ("extra",)),
]


def java_source(tmp_path: Path) -> Path:
    blocks = re.findall(r"```java\n(.*?)```", DOCS.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1
    source = tmp_path / "SotaBridge.java"
    source.write_text(blocks[0], encoding="utf-8")
    return source


def summary(frame: Frame) -> tuple[object, ...]:
    """What both bridges must agree on: seq, verb, error code or fields (bridge name aside)."""
    if frame.verb == "ERR":
        return (frame.seq, "ERR", frame.error()[0])
    return (frame.seq, "OK", tuple(a for a in frame.args if not a.startswith("BRIDGE=")))


def test_java_bridge_answers_like_the_emulator(tmp_path: Path) -> None:
    """Fed the same bytes, with garbage, the Java bridge gives the emulator's answers."""
    stream = b"boot noise\r\n\x00\xff" + b"".join(r.encode() for r in REQUESTS)
    stream += b"$99 PING*00000000\n"  # bad CRC: no answer from either
    result = subprocess.run(
        [str(JAVA), str(java_source(tmp_path))], input=stream, capture_output=True, timeout=120
    )
    assert result.returncode == 0, result.stderr.decode()
    java = [summary(f) for f in FrameDecoder().feed(result.stdout)]
    python = [summary(f) for f in FrameDecoder().feed(SotaEmulator().feed(stream))]
    assert java == python
    assert len(java) == len(REQUESTS)
    assert {f[2] for f in java if f[1] == "ERR"} == {1, 2, 3, 4, 5}


@pytest.fixture
def java_bridge(tmp_path: Path) -> Iterator[str]:
    """The Java bridge serving a real pty; yields the device path."""
    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    process = subprocess.Popen(
        [str(JAVA), str(java_source(tmp_path))], stdin=master, stdout=master, stderr=subprocess.PIPE
    )
    try:
        assert process.stderr is not None
        assert process.stderr.readline() == b"sota bridge ready\n"
        yield os.ttyname(slave)
    finally:
        process.kill()
        process.wait(timeout=30)
        assert process.stderr is not None
        process.stderr.close()
        os.close(master)
        os.close(slave)


def test_driver_drives_the_java_bridge(java_bridge: str) -> None:
    """The real driver shakes hands with the Java bridge on a pty and round-trips commands."""
    pytest.importorskip("serial")
    from speechbandit.adapters.sota import SotaDriver
    from speechbandit.errors import RequestRejectedError

    with SotaDriver.open(java_bridge, timeout=0.5, retries=4) as sota:
        assert sota.bridge == "java-reference-bridge/1"
        assert sota.pose(duration_ms=300, HEAD_Y=20.5) and sota.mouth(9)
        assert sota.say_gestures("Thank you! It is on your left.") == ["bow", "point_right"]
        with pytest.raises(RequestRejectedError) as caught:
            sota._command("raw", "POSE", ("100", "HEAD_P=60"))  # past the driver's own checks
        assert caught.value.code == 3
        state = sota.state()
        assert state is not None
        assert (
            state.mouth == 9 and state.last_gesture == "point_right" and state.gestures_played == 2
        )
