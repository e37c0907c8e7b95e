"""SotaDriver against the real emulator over a real pseudo-terminal (and a TCP socket)."""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings

from speechbandit import InvalidArgumentError, MissingExtraError
from speechbandit.adapters.sota import GESTURES, ErrorCode, SotaDriver, SotaEmulator
from speechbandit.adapters.sota.protocol import Frame
from speechbandit.errors import (
    ClosedError,
    DroppedCommandWarning,
    ProtocolError,
    RequestRejectedError,
    UnavailableError,
    UnknownNameError,
    UnsupportedVersionError,
)

from .strategies import sota_bad_angles, sota_poses

serial = pytest.importorskip("serial")

#: Short timeouts keep the file fast; generous retries keep it robust on a loaded machine.
FAST: dict[str, Any] = {
    "timeout": 0.05,
    "retries": 6,
    "reconnect_delay": 0.02,
    "max_reconnect_delay": 0.1,
}


def fd_count() -> int:
    return len(os.listdir("/proc/self/fd"))


def eventually(action: Any, deadline_s: float = 10.0) -> Any:
    """Call ``action`` until it returns something truthy, or fail after the deadline."""
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        result = action()
        if result:
            return result
        time.sleep(0.02)
    raise AssertionError("the condition never became true")


@pytest.fixture
def robot() -> Iterator[SotaEmulator]:
    with SotaEmulator.on_pty(sounds={"hello.wav", "chime.wav"}, seed=5) as emulator:
        yield emulator


@pytest.fixture
def sota(robot: SotaEmulator) -> Iterator[SotaDriver]:
    with SotaDriver.open(robot.port, **FAST) as driver:
        yield driver


def test_handshake_and_ping(robot: SotaEmulator, sota: SotaDriver) -> None:
    """Opening shakes hands (HELLO first), and ping measures a positive round trip."""
    assert sota.connected and sota.bridge == "sota-emulator/0.1.0"
    rtt = sota.ping()
    assert rtt is not None and 0 < rtt < 5
    assert robot.state.executed[:2] == ["HELLO", "PING"]
    assert "connected" in repr(sota)


def test_commands_round_trip_to_the_robot_state(robot: SotaEmulator, sota: SotaDriver) -> None:
    """pose, leds, mouth, gesture, play, stop and state all reach the robot and come back."""
    assert sota.pose(duration_ms=400, HEAD_Y=-12.34, L_SHOULDER=-180, HEAD_P=5)
    assert sota.leds((10, 20, 30))
    assert sota.leds(right=(255, 0, 0))
    assert sota.mouth(200)
    assert sota.play("hello.wav")
    state = sota.state()
    assert state is not None
    assert state.pose["HEAD_Y"] == -12.3 and state.pose["L_SHOULDER"] == -180.0
    assert state.pose["HEAD_P"] == 5.0 and state.pose["BODY_Y"] == 0.0
    assert state.left_eye == (10, 20, 30) and state.right_eye == (255, 0, 0)
    assert state.mouth == 200 and state.sound == "hello.wav"
    assert sota.gesture("bow")
    assert sota.stop()
    state = sota.state()
    assert state is not None
    assert state.sound is None and state.gestures_played == 1 and state.last_gesture == "bow"
    assert state.motions_queued == 0
    assert robot.state.gestures == ["bow"] and robot.state.sounds == ["hello.wav"]


def test_say_gestures_plays_what_the_words_call_for(robot: SotaEmulator, sota: SotaDriver) -> None:
    """say_gestures queues the table's gestures for English and Japanese utterances."""
    assert sota.say_gestures("Hello! The lift is on your right.") == ["wave", "point_left"]
    assert sota.say_gestures("トイレは左です。ありがとうございました。") == ["point_right", "bow"]
    assert sota.say_gestures("The weather is nice.") == []
    assert robot.state.gestures == ["wave", "point_left", "point_right", "bow"]


@settings(max_examples=20, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(pose=sota_poses())
def test_any_valid_pose_arrives(
    robot: SotaEmulator, sota: SotaDriver, pose: dict[str, float]
) -> None:
    """Every valid pose reaches the robot to the tenth of a degree."""
    assert sota.pose(duration_ms=0, **pose)
    state = robot.state
    for axis, value in pose.items():
        assert math.isclose(state.pose[axis], round(value * 10) / 10)


@settings(max_examples=30, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(bad=sota_bad_angles())
def test_bad_poses_raise_before_sending(
    robot: SotaEmulator, sota: SotaDriver, bad: tuple[str, object]
) -> None:
    """An angle out of range, NaN or not a number raises a ValueError and sends nothing."""
    frames = robot.stats.frames
    with pytest.raises(ValueError, match=bad[0]):
        sota.pose(duration_ms=100, **{bad[0]: bad[1]})  # type: ignore[arg-type]
    assert robot.stats.frames == frames


@pytest.mark.parametrize(
    "call",
    [
        lambda s: s.pose(duration_ms=100, NECK=0),
        lambda s: s.pose(duration_ms=-1, HEAD_Y=0),
        lambda s: s.pose(duration_ms=1.5, HEAD_Y=0),
        lambda s: s.pose(duration_ms=100),
        lambda s: s.leds(),
        lambda s: s.leds((0, 0, 256)),
        lambda s: s.leds(left=(0, 0)),
        lambda s: s.mouth(-1),
        lambda s: s.mouth(True),
        lambda s: s.gesture("moonwalk"),
        lambda s: s.play("two words"),
        lambda s: s.play(3),
        lambda s: s.say_gestures(b"left"),
    ],
)
def test_invalid_calls_raise_before_sending(
    robot: SotaEmulator, sota: SotaDriver, call: Any
) -> None:
    """Every invalid argument raises an InvalidArgumentError and nothing reaches the robot."""
    frames = robot.stats.frames
    with pytest.raises(InvalidArgumentError):
        call(sota)
    assert robot.stats.frames == frames


def test_unknown_gesture_names_the_library(sota: SotaDriver) -> None:
    """An unknown gesture raises UnknownNameError listing the known ones."""
    with pytest.raises(UnknownNameError, match="point_left"):
        sota.gesture("moonwalk")


def test_bridge_errors_raise_or_drop(robot: SotaEmulator) -> None:
    """ERR replies raise RequestRejectedError with the code, or warn and return False (drop)."""
    with SotaDriver.open(robot.port, **FAST) as sota:
        with pytest.raises(RequestRejectedError) as caught:
            sota.play("missing.wav")
        assert caught.value.code == ErrorCode.NOT_FOUND and "missing.wav" in str(caught.value)
        assert sota.connected  # a refused command is not a broken link
    with SotaDriver.open(robot.port, on_failure="drop", **FAST) as sota:
        with pytest.warns(DroppedCommandWarning, match="missing.wav"):
            assert sota.play("missing.wav") is False
        assert sota.stats.dropped == 1


def test_noise_on_the_line_is_skipped(robot: SotaEmulator, sota: SotaDriver) -> None:
    """With garbage before every reply, every command still gets its answer."""
    robot.noise = 1.0
    for level in range(30):
        assert sota.mouth(level)
    assert robot.state.mouth == 29
    assert robot.stats.noisy_replies >= 30
    assert robot.state.executed.count("MOUTH") == 30


def test_garbage_from_the_host_side_is_skipped(robot: SotaEmulator) -> None:
    """Garbage sent to the bridge before a frame is dropped and the frame still answered."""
    hello = Frame(1, "HELLO", ("1", "raw")).encode()
    with serial.serial_for_url(robot.port, timeout=2) as raw:
        raw.write(b"\x00\xff\r\x03 $$junk*\n")  # a garbage line
        raw.write(b"more junk" + hello[:-10] + b"00000000\n")  # garbage, then a bad CRC
        raw.write(b"junk glued to the frame" + hello)
        assert raw.read_until(b"\n").startswith(b"$1 OK PROTO=1")
    assert robot.stats.rejected == 2


def test_dropped_replies_are_resent_and_executed_once(
    robot: SotaEmulator, sota: SotaDriver
) -> None:
    """Lost replies make the driver resend with the same seq; the bridge executes once."""
    robot.drop_next(3)
    assert sota.play("chime.wav")
    assert robot.state.sounds == ["chime.wav"]
    assert robot.stats.duplicates >= 3
    assert sota.stats.resends >= 3


def test_random_drops_and_duplicates_never_double_execute(robot: SotaEmulator) -> None:
    """Under seeded random drops and duplicated replies, 40 commands each run exactly once."""
    robot.drop_replies, robot.duplicate_replies = 0.25, 0.3
    with SotaDriver.open(robot.port, **{**FAST, "retries": 12}) as sota:
        for level in range(40):
            assert sota.mouth(level)
        assert robot.state.executed.count("MOUTH") == 40 and robot.state.mouth == 39
        assert sota.stats.stale_replies >= 1 and sota.stats.resends >= 1
        assert robot.stats.replies_dropped >= 1 and robot.stats.replies_duplicated >= 1


def test_late_replies_are_matched_by_seq(robot: SotaEmulator) -> None:
    """A bridge slower than the timeout still gets each command run once, replies matched by seq."""
    robot.reply_delay = 0.03
    with SotaDriver.open(robot.port, timeout=0.02, retries=60) as sota:
        for level in range(3):
            assert sota.mouth(level)
        assert sota.stats.resends >= 1
    assert robot.state.executed.count("MOUTH") == 3 and robot.state.mouth == 2


def test_silent_robot_fails_fast(robot: SotaEmulator) -> None:
    """No reply at all raises UnavailableError after the resends; later calls fail immediately."""
    with SotaDriver.open(
        robot.port, timeout=0.02, retries=2, reconnect_delay=30, max_reconnect_delay=60
    ) as sota:
        robot.drop_replies = 1.0
        with pytest.raises(UnavailableError, match="3 tries"):
            sota.ping()
        assert not sota.connected and 20 < sota.next_reconnect_in <= 30
        attempts = sota.stats.connect_attempts
        start = time.monotonic()
        for _ in range(20):
            with pytest.raises(UnavailableError, match="next attempt"):
                sota.pose(duration_ms=100, HEAD_Y=0)
        assert time.monotonic() - start < 5  # no waiting on the dead robot
        assert sota.stats.connect_attempts == attempts


def test_drop_mode_keeps_the_loop_going(robot: SotaEmulator) -> None:
    """With on_failure='drop', a silent robot turns every call into a warning, never an error."""
    with SotaDriver.open(robot.port, on_failure="drop", timeout=0.02, retries=1) as sota:
        robot.drop_replies = 1.0
        with pytest.warns(DroppedCommandWarning):
            assert sota.pose(duration_ms=100, HEAD_Y=10) is False
        with pytest.warns(DroppedCommandWarning):
            assert sota.ping() is None
        with pytest.warns(DroppedCommandWarning):
            assert sota.state() is None
        with pytest.warns(DroppedCommandWarning):
            assert sota.say_gestures("on your left") == []
        assert sota.stats.dropped == 4
        with pytest.raises(InvalidArgumentError):  # bad arguments still raise
            sota.mouth(999)


def test_port_vanishes_and_comes_back(tmp_path: Path) -> None:
    """When the port disappears calls fail; when it returns the driver reconnects by itself."""
    link = tmp_path / "ttySota"
    with SotaEmulator.on_pty(link=link) as robot, SotaDriver.open(str(link), **FAST) as sota:
        assert sota.mouth(1)
        robot.hangup()
        with pytest.raises(UnavailableError):
            sota.mouth(2)
        assert not sota.connected
        eventually(lambda: sota.next_reconnect_in == 0)
        with pytest.raises(UnavailableError, match="cannot open"):  # the retry finds no port
            sota.mouth(3)
        robot.reopen()

        def recovered() -> bool:
            try:
                return sota.mouth(4)
            except UnavailableError:
                return False

        assert eventually(recovered)
        assert sota.connected and sota.stats.connects == 2
        assert sota.stats.connect_attempts >= 3
        assert robot.state.mouth == 4


def test_reconnect_backoff_doubles_up_to_the_maximum(tmp_path: Path) -> None:
    """Each failed reconnect doubles the wait before the next, up to max_reconnect_delay."""
    link = tmp_path / "ttySota"
    options = {"timeout": 0.05, "reconnect_delay": 10, "max_reconnect_delay": 30}
    with SotaEmulator.on_pty(link=link) as robot, SotaDriver.open(str(link), **options) as sota:
        robot.hangup()
        with pytest.raises(UnavailableError):
            sota.ping()
        assert 5 < sota.next_reconnect_in <= 10
        waits = []
        for _ in range(3):
            with pytest.raises(UnavailableError, match="cannot open"):
                sota.reconnect()
            waits.append(sota.next_reconnect_in)
        assert 15 < waits[0] <= 20 and 25 < waits[1] <= 30 and 25 < waits[2] <= 30
        robot.reopen()
        assert sota.reconnect() and sota.ping() is not None


def test_exclusive_access(robot: SotaEmulator, sota: SotaDriver) -> None:
    """A second driver on the same device is refused while the first holds it."""
    with pytest.raises(UnavailableError, match="lock"):
        SotaDriver.open(robot.port, **FAST)
    assert sota.ping() is not None


def test_version_mismatch_is_a_clear_error() -> None:
    """A bridge of another protocol version: open() raises UnsupportedVersionError, either mode."""
    fds = fd_count()
    with SotaEmulator.on_pty(protocol_version=2) as robot:
        for mode in ("raise", "drop"):
            with pytest.raises(UnsupportedVersionError, match="bridge speaks protocol 2.*speaks 1"):
                SotaDriver.open(robot.port, on_failure=mode, **FAST)
    assert fd_count() == fds


def test_socket_url() -> None:
    """socket:// URLs reach the emulator's TCP transport; exclusive is not applied to them."""
    with SotaEmulator.on_pty(tcp=True) as robot:
        assert robot.url is not None
        with SotaDriver.open(robot.url, **FAST) as sota:
            assert sota.gesture("nod") and robot.state.gestures == ["nod"]


def test_loop_url_is_diagnosed_as_an_echo() -> None:
    """loop:// echoes the driver's own frames: a clear ProtocolError, not a hang."""
    with pytest.raises(ProtocolError, match="echoes"):
        SotaDriver.open("loop://", **FAST)


def test_missing_port_raises_or_keeps_trying(tmp_path: Path) -> None:
    """A missing device raises UnavailableError, or in drop mode warns and keeps reconnecting."""
    missing = str(tmp_path / "nothing")
    with pytest.raises(UnavailableError, match="cannot open"):
        SotaDriver.open(missing, **FAST)
    with pytest.raises(UnavailableError, match="cannot open"):  # nothing listens on port 1
        SotaDriver.open("socket://127.0.0.1:1", **FAST)
    with pytest.warns(DroppedCommandWarning, match="connect"):
        sota = SotaDriver.open(missing, on_failure="drop", **FAST)
    with sota:
        assert not sota.connected
        with pytest.warns(DroppedCommandWarning):
            assert sota.mouth(1) is False


@pytest.mark.parametrize(
    ("url", "options"),
    [
        ("nope://x", {}),
        ("", {}),
        ("loop://", {"timeout": 0}),
        ("loop://", {"timeout": math.nan}),
        ("loop://", {"write_timeout": -1}),
        ("loop://", {"baudrate": 0}),
        ("loop://", {"retries": -1}),
        ("loop://", {"on_failure": "ignore"}),
        ("loop://", {"reconnect_delay": 5, "max_reconnect_delay": 1}),
        ("loop://", {"word_gestures": [("left", "moonwalk")]}),
        ("loop://", {"word_gestures": [("left",)]}),
        (
            "loop://",  # the table's "left" mirrors to point_right, missing from the library
            {
                "gestures": {k: v for k, v in GESTURES.items() if k != "point_right"},
                "word_gestures": [("left", "point_left")],
            },
        ),
        ("loop://", {"gestures": {"bow": GESTURES["nod"]}}),
    ],
)
def test_bad_open_arguments(url: str, options: dict[str, Any]) -> None:
    """Bad URLs and options raise InvalidArgumentError (a ValueError) before any handshake."""
    with pytest.raises(InvalidArgumentError):
        SotaDriver.open(url, **options)


def test_closed_driver_refuses_calls(robot: SotaEmulator) -> None:
    """After close() (idempotent) every call raises ClosedError, also in drop mode."""
    sota = SotaDriver.open(robot.port, on_failure="drop", **FAST)
    sota.close()
    sota.close()
    with pytest.raises(ClosedError, match="closed"):
        sota.ping()
    with pytest.raises(ClosedError, match="closed"):
        sota.reconnect()


def test_threads_share_a_driver(robot: SotaEmulator, sota: SotaDriver) -> None:
    """Commands from several threads are serialised: each arrives exactly once."""
    errors: list[BaseException] = []

    def work(offset: int) -> None:
        try:
            for level in range(10):
                sota.mouth(offset + level)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i * 10,)) for i in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors
    assert robot.state.executed.count("MOUTH") == 30


def test_no_fds_leak_across_open_and_close(robot: SotaEmulator) -> None:
    """Opening and closing drivers, failing ones included, leaves no file descriptor behind."""
    before = fd_count()
    for _ in range(5):
        with SotaDriver.open(robot.port, **FAST) as sota:
            sota.ping()
    with pytest.raises(ProtocolError):
        SotaDriver.open("loop://", **FAST)
    assert fd_count() == before


def test_missing_pyserial_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without pyserial, open() raises MissingExtraError naming the 'serial' extra."""
    monkeypatch.setitem(sys.modules, "serial", None)
    with pytest.raises(MissingExtraError, match=r"pip install '\.\[serial\]'"):
        SotaDriver.open("loop://")
