"""The Sota bridge emulator: frame validation, handshake, de-duplication, state, transports."""

from __future__ import annotations

import os
import socket
import threading
from pathlib import Path

import pytest

from speechbandit import InvalidArgumentError
from speechbandit.adapters.sota import GESTURES, SotaEmulator
from speechbandit.adapters.sota.emulator import MAX_QUEUED_MOTIONS
from speechbandit.adapters.sota.protocol import ErrorCode, Frame, FrameDecoder


class Host:
    """Talks to an emulator through ``feed`` and decodes its answers."""

    def __init__(self, emulator: SotaEmulator) -> None:
        self.emulator = emulator
        self.seq = 0
        self.decoder = FrameDecoder()

    def send(self, verb: str, *args: str) -> Frame:
        self.seq += 1
        replies = self.decoder.feed(self.emulator.feed(Frame(self.seq, verb, args).encode()))
        assert len(replies) == 1
        assert replies[0].seq == self.seq
        return replies[0]

    def hello(self) -> Frame:
        return self.send("HELLO", "1", "test")


def error_code(reply: Frame) -> int:
    return reply.error()[0]


def fd_count() -> int:
    return len(os.listdir("/proc/self/fd"))


@pytest.fixture
def host() -> Host:
    emulator = SotaEmulator(sounds={"hello.wav", "chime.wav"})
    robot = Host(emulator)
    assert robot.hello().verb == "OK"
    return robot


def test_commands_before_the_handshake_are_refused() -> None:
    """Anything but HELLO before the handshake is answered NOT_READY and not executed."""
    robot = Host(SotaEmulator())
    assert error_code(robot.send("PING")) == ErrorCode.NOT_READY
    assert robot.hello().args == ("PROTO=1", "BRIDGE=sota-emulator/0.1.0")
    assert robot.send("PING").verb == "OK"
    assert robot.emulator.state.executed == ["HELLO", "PING"]


def test_version_mismatch_is_refused() -> None:
    """A bridge speaking protocol 2 answers HELLO 1 with ERR VERSION and stays not ready."""
    robot = Host(SotaEmulator(protocol_version=2))
    reply = robot.hello()
    assert error_code(reply) == ErrorCode.VERSION
    assert "protocol 2" in reply.error()[1]
    assert error_code(robot.send("PING")) == ErrorCode.NOT_READY


def test_state_follows_commands(host: Host) -> None:
    """Pose, LEDs, mouth, gestures and sounds change the state, and STATE reports it."""
    assert host.send("POSE", "500", "HEAD_Y=300", "R_SHOULDER=0").verb == "OK"
    assert host.send("LED", "L=255,0,0").verb == "OK"
    assert host.send("LED", "R=0,0,255").verb == "OK"
    assert host.send("MOUTH", "128").verb == "OK"
    assert host.send("GESTURE", *GESTURES["nod"].wire_args()).verb == "OK"
    assert host.send("PLAY", "hello.wav").verb == "OK"
    state = host.emulator.state
    assert state.pose["HEAD_Y"] == 30.0 and state.pose["R_SHOULDER"] == 0.0
    assert state.left_eye == (255, 0, 0) and state.right_eye == (0, 0, 255)
    assert state.mouth == 128 and state.gestures == ["nod"] and state.sound == "hello.wav"
    fields = dict(arg.split("=") for arg in host.send("STATE").args)
    assert fields["HEAD_Y"] == "300" and fields["HEAD_P"] == "0"  # the nod ends level
    assert fields["L"] == "255,0,0" and fields["SOUND"] == "hello.wav"
    assert fields["GESTURES"] == "1" and fields["LAST"] == "nod" and int(fields["QUEUE"]) >= 1
    assert host.send("STOP").verb == "OK"
    fields = dict(arg.split("=") for arg in host.send("STATE").args)
    assert fields["SOUND"] == "-" and fields["QUEUE"] == "0"


@pytest.mark.parametrize(
    ("verb", "args", "code"),
    [
        ("DANCE", (), ErrorCode.UNKNOWN_COMMAND),
        ("PING", ("extra",), ErrorCode.MALFORMED),
        ("POSE", ("500", "HEAD_P=60"), ErrorCode.OUT_OF_RANGE),
        ("POSE", ("500", "TAIL=0"), ErrorCode.MALFORMED),
        ("LED", (), ErrorCode.MALFORMED),
        ("LED", ("L=1,2,3", "L=1,2,3"), ErrorCode.MALFORMED),
        ("LED", ("X=1,2,3",), ErrorCode.MALFORMED),
        ("LED", ("L=1,2,300",), ErrorCode.OUT_OF_RANGE),
        ("MOUTH", ("256",), ErrorCode.OUT_OF_RANGE),
        ("MOUTH", ("-1",), ErrorCode.MALFORMED),
        ("GESTURE", ("nod",), ErrorCode.MALFORMED),
        ("GESTURE", ("Nod", "100:HEAD_P=0"), ErrorCode.MALFORMED),
        ("GESTURE", ("nod", "100:HEAD_P=60"), ErrorCode.OUT_OF_RANGE),
        ("PLAY", ("../etc/passwd",), ErrorCode.MALFORMED),
        ("PLAY", ("missing.wav",), ErrorCode.NOT_FOUND),
        ("HELLO", ("x",), ErrorCode.MALFORMED),
    ],
)
def test_invalid_commands_get_the_documented_code(
    host: Host, verb: str, args: tuple[str, ...], code: ErrorCode
) -> None:
    """Each invalid command is answered with its error code and changes nothing."""
    before = host.emulator.state
    assert error_code(host.send(verb, *args)) == code
    assert host.emulator.state == before


def test_resends_are_answered_from_memory(host: Host) -> None:
    """The same frame twice executes once and gets the same reply; a new seq executes again."""
    frame = Frame(50, "PLAY", ("chime.wav",)).encode()
    first = host.emulator.feed(frame)
    assert host.emulator.feed(frame) == first
    assert host.emulator.state.sounds == ["chime.wav"]
    assert host.emulator.stats.duplicates == 1
    host.emulator.feed(Frame(50, "PLAY", ("hello.wav",)).encode())  # same seq, new body
    host.emulator.feed(Frame(51, "PLAY", ("chime.wav",)).encode())
    assert host.emulator.state.sounds == ["chime.wav", "hello.wav", "chime.wav"]


def test_garbage_and_bad_frames_are_counted_not_answered(host: Host) -> None:
    """Garbage lines, bad CRCs and stray replies are dropped silently and counted."""
    assert host.emulator.feed(b"\x00\xff\r\x03noise\n$1 PING*00000000\n") == b""
    assert host.emulator.feed(Frame.ok(9).encode()) == b""
    assert host.emulator.stats.rejected == 3
    assert host.send("PING").verb == "OK"


def test_gestures_queue_up_to_the_limit(host: Host) -> None:
    """Gestures queue behind each other; one more than the queue holds is refused BUSY."""
    wave = GESTURES["wave"].wire_args()
    for _ in range(MAX_QUEUED_MOTIONS):
        assert host.send("GESTURE", *wave).verb == "OK"
    assert error_code(host.send("GESTURE", *wave)) == ErrorCode.BUSY
    assert host.send("STOP").verb == "OK"
    assert host.send("GESTURE", *wave).verb == "OK"


@pytest.mark.parametrize(
    "options",
    [
        {"drop_replies": 1.5},
        {"duplicate_replies": -0.1},
        {"noise": float("nan")},
        {"reply_delay": -1},
        {"protocol_version": 0},
        {"sounds": "hello.wav"},
    ],
)
def test_emulator_options_are_validated(options: dict[str, object]) -> None:
    """Bad fault probabilities, delays, versions and sound lists raise InvalidArgumentError."""
    with pytest.raises(InvalidArgumentError):
        SotaEmulator(**options)  # type: ignore[arg-type]


def test_pty_emulator_serves_raw_bytes_and_closes_cleanly() -> None:
    """On a pty the emulator answers untranslated bytes, and close() frees fds and thread."""
    fds, threads = fd_count(), threading.active_count()
    with SotaEmulator.on_pty() as emulator:
        assert os.path.realpath(emulator.port) == emulator.device
        fd = os.open(emulator.port, os.O_RDWR | os.O_NOCTTY)
        try:
            # \r and \x03 would be translated or turned into a signal in cooked mode.
            os.write(fd, b"\r\x03\n" + Frame(1, "HELLO", ("1", "raw")).encode())
            decoder, replies = FrameDecoder(), []
            while not replies:
                replies = decoder.feed(os.read(fd, 1024))
            assert replies[0].verb == "OK"
        finally:
            os.close(fd)
        assert emulator.stats.rejected == 1
    assert fd_count() == fds
    assert threading.active_count() == threads


def test_link_follows_hangup_and_reopen(tmp_path: Path) -> None:
    """The symlink disappears on hangup and points at the new pty after reopen."""
    link = tmp_path / "sota"
    with SotaEmulator.on_pty(link=link) as emulator:
        assert emulator.port == str(link) and link.is_symlink()
        emulator.hangup()
        assert not link.exists() and emulator.device is None
        emulator.reopen()
        assert os.path.realpath(link) == emulator.device
    assert not link.is_symlink()


def test_tcp_transport_answers_and_replaces_old_clients() -> None:
    """The socket transport answers frames; a second client replaces the first."""
    with SotaEmulator.on_pty(tcp=True) as emulator:
        assert emulator.url is not None and emulator.url.startswith("socket://127.0.0.1:")
        host, port = emulator.url.removeprefix("socket://").split(":")
        for _ in range(2):
            with socket.create_connection((host, int(port)), timeout=5) as client:
                client.sendall(Frame(1, "HELLO", ("1", "tcp")).encode())
                decoder, replies = FrameDecoder(), []
                while not replies:
                    replies = decoder.feed(client.recv(1024))
                assert replies[0].verb == "OK"
    assert emulator.url is None


def test_fault_settings_are_validated_when_changed() -> None:
    """Changing a fault probability or the delay later is validated like the constructor."""
    emulator = SotaEmulator()
    emulator.noise = 0.5
    assert emulator.noise == 0.5
    for name, value in [("noise", 2.0), ("drop_replies", "x"), ("reply_delay", 11)]:
        with pytest.raises(InvalidArgumentError, match=name):
            setattr(emulator, name, value)
    assert emulator.noise == 0.5 and emulator.drop_replies == 0.0


def test_transport_calls_need_a_running_emulator() -> None:
    """hangup, reopen and port on an emulator that is not serving raise clearly."""
    emulator = SotaEmulator()
    with pytest.raises(InvalidArgumentError):
        emulator.hangup()
    with pytest.raises(InvalidArgumentError):
        _ = emulator.port
    with pytest.raises(InvalidArgumentError):
        emulator.drop_next(-1)
