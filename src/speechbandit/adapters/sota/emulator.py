"""The bridge side of the Sota protocol in Python, on a real pseudo-terminal and a TCP socket.

:class:`SotaEmulator` does what the bridge program on the robot does
(docs/sota-protocol.md): it validates every frame, answers ``OK``/``ERR``,
de-duplicates resends by sequence number and keeps the robot's state. Seeded
fault injection (dropped, duplicated and noisy replies, a reply delay) lets
tests show that the driver survives a bad line.
"""

from __future__ import annotations

import copy
import os
import queue
import re
import select
import socket
import threading
import time
import tty
from collections.abc import Callable, Collection
from pathlib import Path
from typing import Final

import attrs
import numpy as np

from ...checks import number
from ...closable import Closable
from ...errors import InvalidArgumentError, RequestRejectedError, UnavailableError
from .axes import AXES, HOME_POSE, from_tenths
from .protocol import (
    MAX_KEYFRAMES,
    PROTOCOL_VERSION,
    ErrorCode,
    Frame,
    FrameDecoder,
    check_gesture_name,
    check_sound_name,
    encode_color,
    parse_color,
    parse_keyframe,
    parse_pose,
    wire_error,
)

__all__ = ["EmulatorStats", "RobotState", "SotaEmulator"]

#: How the emulator introduces itself in the handshake.
BRIDGE_NAME: Final = "sota-emulator/0.1.0"
#: Gestures queue behind each other; a bridge may refuse more than this with BUSY.
MAX_QUEUED_MOTIONS: Final = 8
_POLL_S: Final = 0.5
_DIGITS: Final = re.compile(r"[0-9]{1,6}")


@attrs.define
class RobotState:
    """What the emulated robot is doing, and what it has done."""

    #: Target angle of every axis, degrees.
    pose: dict[str, float] = attrs.field(factory=lambda: dict(HOME_POSE))
    left_eye: tuple[int, int, int] = (0, 0, 0)
    right_eye: tuple[int, int, int] = (0, 0, 0)
    mouth: int = 0
    #: The sound playing now (as far as the bridge knows), or None.
    sound: str | None = None
    #: Every gesture played, in order.
    gestures: list[str] = attrs.field(factory=list)
    #: Every sound started, in order.
    sounds: list[str] = attrs.field(factory=list)
    #: The verb of every command executed (resends answered from memory are not executed).
    executed: list[str] = attrs.field(factory=list)


@attrs.define
class EmulatorStats:
    """Counters of what crossed the line."""

    #: Requests with a valid CRC.
    frames: int = 0
    #: Lines dropped for garbage, a bad CRC or a stray reply.
    rejected: int = 0
    #: Resends answered from the de-duplication memory.
    duplicates: int = 0
    replies_dropped: int = 0
    replies_duplicated: int = 0
    #: Replies sent with garbage before them.
    noisy_replies: int = 0


_PROBABILITY = number(low=0, high=1)
_DELAY = number(low=0, high=10)
_COUNT = number(integer=True, low=0, high=10**6)


def _check_probability(name: str, value: object) -> float:
    return _PROBABILITY(name, value)


class _Session:
    """One host connection: its decoder, its handshake and its de-duplication memory."""

    def __init__(self, emulator: SotaEmulator) -> None:
        self._emulator = emulator
        self.decoder = FrameDecoder()
        self._ready = False
        self._last: tuple[tuple[int, bytes], Frame] | None = None

    def feed(self, data: bytes) -> list[Frame]:
        emulator = self._emulator
        before = self.decoder.rejected
        frames = self.decoder.feed(data)
        replies = []
        with emulator._lock:
            emulator._stats.rejected += self.decoder.rejected - before
            for frame in frames:
                if frame.is_reply:
                    emulator._stats.rejected += 1
                    continue
                emulator._stats.frames += 1
                replies.append(self._answer(frame))
        return replies

    def _answer(self, frame: Frame) -> Frame:
        key = (frame.seq, frame.body)
        if self._last is not None and self._last[0] == key:
            self._emulator._stats.duplicates += 1
            return self._last[1]
        if frame.verb == "HELLO":
            reply = self._emulator._hello(frame)
            self._ready = reply.verb == "OK"
        elif not self._ready:
            reply = Frame.err(frame.seq, ErrorCode.NOT_READY, "send HELLO first")
        else:
            reply = self._emulator._execute(frame)
        self._last = (key, reply)
        return reply


class SotaEmulator(Closable):
    """The Sota bridge in Python: validates frames, answers them, keeps the robot's state.

    Parameters
    ----------
    seed
        Seeds the fault injection.
    drop_replies, duplicate_replies, noise
        Probability that a reply is lost, sent twice, or preceded by random
        garbage bytes.
    reply_delay
        Seconds to wait before each reply, as a slow robot would.
    protocol_version
        The protocol version the bridge speaks; anything but
        :data:`~speechbandit.adapters.sota.protocol.PROTOCOL_VERSION` makes the
        handshake fail.
    sounds
        The sound names ``PLAY`` accepts (``None``: any valid name).
    log
        Called with a line for every command executed.

    Examples
    --------
    Without a transport, :meth:`feed` answers bytes with bytes:

    >>> from speechbandit.adapters.sota.protocol import Frame
    >>> emulator = SotaEmulator()
    >>> emulator.feed(Frame(1, "HELLO", ("1", "doctest")).encode())  # doctest: +ELLIPSIS
    b'$1 OK PROTO=1 BRIDGE=sota-emulator/0.1.0*...\\n'
    >>> emulator.feed(Frame(2, "MOUTH", ("300",)).encode())  # doctest: +ELLIPSIS
    b'$2 ERR 3 mouth 300 is outside 0..255*...\\n'

    On a pseudo-terminal, for a driver (see docs/adapters-sota.md):

    >>> with SotaEmulator.on_pty() as emulator:
    ...     emulator.port.startswith("/dev/")
    True
    """

    def __init__(
        self,
        *,
        seed: int | None = None,
        drop_replies: float = 0.0,
        duplicate_replies: float = 0.0,
        noise: float = 0.0,
        reply_delay: float = 0.0,
        protocol_version: int = PROTOCOL_VERSION,
        sounds: Collection[str] | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.drop_replies = drop_replies
        self.duplicate_replies = duplicate_replies
        self.noise = noise
        self.reply_delay = reply_delay
        if not isinstance(protocol_version, int) or protocol_version < 1:
            raise InvalidArgumentError(f"protocol_version={protocol_version!r} is not >= 1")
        self.protocol_version = protocol_version
        if isinstance(sounds, str):
            raise InvalidArgumentError("sounds must be a collection of names, not one string")
        self.sounds = None if sounds is None else frozenset(sounds)
        self.log = log
        self._rng = np.random.default_rng(seed)
        self._lock = threading.Lock()
        self._state = RobotState()
        self._stats = EmulatorStats()
        self._drop_next = 0
        self._motion_ends: list[float] = []
        self._session = _Session(self)
        # Transports, owned by the serving thread once it runs.
        self._thread: threading.Thread | None = None
        self._requests: queue.SimpleQueue[tuple[Callable[[], None], threading.Event]] = (
            queue.SimpleQueue()
        )
        self._stop = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self._master = -1
        self._slave = -1
        self._pty_session: _Session | None = None
        self._slave_path: str | None = None
        self._link: Path | None = None
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._client_session: _Session | None = None
        self._error: BaseException | None = None

    # -- fault injection (settable while serving) -----------------------------

    @property
    def drop_replies(self) -> float:
        """Probability that a reply is lost."""
        return self._drop_replies

    @drop_replies.setter
    def drop_replies(self, value: float) -> None:
        self._drop_replies = _check_probability("drop_replies", value)

    @property
    def duplicate_replies(self) -> float:
        """Probability that a reply is sent twice."""
        return self._duplicate_replies

    @duplicate_replies.setter
    def duplicate_replies(self, value: float) -> None:
        self._duplicate_replies = _check_probability("duplicate_replies", value)

    @property
    def noise(self) -> float:
        """Probability that random garbage precedes a reply."""
        return self._noise

    @noise.setter
    def noise(self, value: float) -> None:
        self._noise = _check_probability("noise", value)

    @property
    def reply_delay(self) -> float:
        """Seconds the bridge waits before each reply."""
        return self._reply_delay

    @reply_delay.setter
    def reply_delay(self, value: float) -> None:
        self._reply_delay = _DELAY("reply_delay", value)

    # -- starting and stopping ------------------------------------------------

    @classmethod
    def on_pty(
        cls,
        *,
        link: str | os.PathLike[str] | None = None,
        tcp: bool = False,
        tcp_port: int = 0,
        **options: object,
    ) -> SotaEmulator:
        """Start an emulator on a new pseudo-terminal, serving in a background thread.

        Parameters
        ----------
        link
            A symlink to create to the pty's device (like udev's
            ``/dev/serial/by-id`` names): it survives :meth:`hangup` and
            :meth:`reopen`, so a driver can reconnect to the same path.
        tcp, tcp_port
            Also serve ``socket://127.0.0.1:<port>`` (0: any free port), see :attr:`url`.
        **options
            Passed to :class:`SotaEmulator`.
        """
        emulator = cls(**options)  # type: ignore[arg-type]
        if link is not None:
            emulator._link = Path(link)
            if emulator._link.exists() and not emulator._link.is_symlink():
                raise InvalidArgumentError(f"link={str(link)!r} exists and is not a symlink")
        try:
            emulator._wake_r, emulator._wake_w = os.pipe()
            emulator._open_pty()
            if tcp:
                emulator._open_listener(tcp_port)
        except BaseException:
            emulator._close_transports()
            raise
        emulator._thread = threading.Thread(
            target=emulator._serve, name="sota-emulator", daemon=True
        )
        emulator._thread.start()
        return emulator

    def close(self) -> None:
        """Stop serving and close the pty, the socket and the link (idempotent)."""
        thread = self._thread
        if thread is not None:
            self._stop.set()
            self._wake()
            thread.join()
            self._thread = None
        self._close_transports()

    @property
    def port(self) -> str:
        """The device path a driver opens: the link if one was given, else the pty slave."""
        if self._link is not None:
            return str(self._link)
        if self._slave_path is None:
            raise InvalidArgumentError("this emulator is not on a pty (use SotaEmulator.on_pty)")
        return self._slave_path

    @property
    def device(self) -> str | None:
        """The pty slave's own path, or None while hung up."""
        return self._slave_path

    @property
    def url(self) -> str | None:
        """``socket://127.0.0.1:<port>`` if serving TCP, else None."""
        if self._listener is None:
            return None
        host, port = self._listener.getsockname()[:2]
        return f"socket://{host}:{port}"

    def hangup(self) -> None:
        """Close the pty and remove the link, as if the robot's USB cable were pulled."""
        self._in_loop(self._close_pty)

    def reopen(self) -> None:
        """Open a new pty (and point the link at it), as if the cable were plugged back in."""
        self._in_loop(self._open_pty)

    # -- state ----------------------------------------------------------------

    @property
    def state(self) -> RobotState:
        """A copy of the robot's state."""
        with self._lock:
            return copy.deepcopy(self._state)

    @property
    def stats(self) -> EmulatorStats:
        """A copy of the line counters."""
        with self._lock:
            return copy.copy(self._stats)

    def drop_next(self, count: int = 1) -> None:
        """Lose the next ``count`` replies, whatever the probabilities say."""
        count = int(_COUNT("count", count))
        with self._lock:
            self._drop_next += count

    def feed(self, data: bytes) -> bytes:
        """Answer received bytes without a transport (faults are not applied)."""
        return b"".join(reply.encode() for reply in self._session.feed(data))

    # -- the bridge -----------------------------------------------------------

    def _hello(self, frame: Frame) -> Frame:
        if not 1 <= len(frame.args) <= 2 or not _DIGITS.fullmatch(frame.args[0]):
            return Frame.err(frame.seq, ErrorCode.MALFORMED, "HELLO <version> [client]")
        offered = int(frame.args[0])
        if offered != self.protocol_version:
            return Frame.err(
                frame.seq,
                ErrorCode.VERSION,
                f"bridge speaks protocol {self.protocol_version}, host offered {offered}",
            )
        self._record(frame)
        return Frame.ok(frame.seq, {"PROTO": self.protocol_version, "BRIDGE": BRIDGE_NAME})

    def _record(self, frame: Frame) -> None:
        self._state.executed.append(frame.verb)
        if self.log is not None:
            self.log(frame.body.decode("ascii"))

    def _execute(self, frame: Frame) -> Frame:
        handler = _COMMANDS.get(frame.verb)
        if handler is None:
            return Frame.err(frame.seq, ErrorCode.UNKNOWN_COMMAND, f"unknown command {frame.verb}")
        try:
            fields = handler(self, frame.args)
        except RequestRejectedError as exc:
            return Frame.err(frame.seq, ErrorCode(exc.code or ErrorCode.MALFORMED), exc.detail)
        self._record(frame)
        return Frame.ok(frame.seq, fields)

    def _no_args(self, args: tuple[str, ...], verb: str) -> None:
        if args:
            raise wire_error(ErrorCode.MALFORMED, f"{verb} takes no arguments")

    def _ping(self, args: tuple[str, ...]) -> dict[str, object]:
        self._no_args(args, "PING")
        return {}

    def _queued_motions(self) -> int:
        now = time.monotonic()
        self._motion_ends = [end for end in self._motion_ends if end > now]
        return len(self._motion_ends)

    def _pose(self, args: tuple[str, ...]) -> dict[str, object]:
        duration, tenths = parse_pose(args)
        # A pose is direct control: it interrupts the motion queue.
        self._motion_ends = [time.monotonic() + duration / 1000]
        self._state.pose.update(from_tenths(tenths))
        return {}

    def _led(self, args: tuple[str, ...]) -> dict[str, object]:
        eyes: dict[str, tuple[int, int, int]] = {}
        for arg in args:
            side, sep, value = arg.partition("=")
            if not sep or side not in ("L", "R") or side in eyes:
                raise wire_error(ErrorCode.MALFORMED, f"{arg!r} is not L=r,g,b or R=r,g,b (once)")
            eyes[side] = parse_color(value)
        if not eyes:
            raise wire_error(ErrorCode.MALFORMED, "LED needs L=r,g,b and/or R=r,g,b")
        self._state.left_eye = eyes.get("L", self._state.left_eye)
        self._state.right_eye = eyes.get("R", self._state.right_eye)
        return {}

    def _mouth(self, args: tuple[str, ...]) -> dict[str, object]:
        if len(args) != 1 or not _DIGITS.fullmatch(args[0]):
            raise wire_error(ErrorCode.MALFORMED, "MOUTH <0..255>")
        level = int(args[0])
        if level > 255:
            raise wire_error(ErrorCode.OUT_OF_RANGE, f"mouth {level} is outside 0..255")
        self._state.mouth = level
        return {}

    def _gesture(self, args: tuple[str, ...]) -> dict[str, object]:
        if not 2 <= len(args) <= 1 + MAX_KEYFRAMES:
            raise wire_error(
                ErrorCode.MALFORMED, f"GESTURE <name> and 1 to {MAX_KEYFRAMES} keyframes"
            )
        check_gesture_name(args[0])
        final: dict[str, float] = {}
        total_ms = 0
        for token in args[1:]:
            duration, tenths = parse_keyframe(token)
            total_ms += duration
            final.update(from_tenths(tenths))
        if self._queued_motions() >= MAX_QUEUED_MOTIONS:
            raise wire_error(ErrorCode.BUSY, f"{MAX_QUEUED_MOTIONS} motions already queued")
        start = max([time.monotonic(), *self._motion_ends])
        self._motion_ends.append(start + total_ms / 1000)
        self._state.pose.update(final)
        self._state.gestures.append(args[0])
        return {}

    def _play(self, args: tuple[str, ...]) -> dict[str, object]:
        if len(args) != 1:
            raise wire_error(ErrorCode.MALFORMED, "PLAY <sound>")
        check_sound_name(args[0])
        if self.sounds is not None and args[0] not in self.sounds:
            raise wire_error(ErrorCode.NOT_FOUND, f"no sound named {args[0]}")
        self._state.sound = args[0]
        self._state.sounds.append(args[0])
        return {}

    def _stop_sound(self, args: tuple[str, ...]) -> dict[str, object]:
        self._no_args(args, "STOP")
        self._state.sound = None
        self._motion_ends = []
        return {}

    def _report(self, args: tuple[str, ...]) -> dict[str, object]:
        self._no_args(args, "STATE")
        state = self._state
        fields: dict[str, object] = {a: round(state.pose[a] * 10) for a in AXES}
        fields.update(
            L=encode_color(state.left_eye),
            R=encode_color(state.right_eye),
            MOUTH=state.mouth,
            SOUND=state.sound or "-",
            GESTURES=len(state.gestures),
            LAST=state.gestures[-1] if state.gestures else "-",
            QUEUE=self._queued_motions(),
        )
        return fields

    # -- transports (run on the serving thread) -------------------------------

    def _wake(self) -> None:
        if self._wake_w >= 0:
            try:
                os.write(self._wake_w, b"x")
            except OSError:
                pass

    def _in_loop(self, action: Callable[[], None]) -> None:
        if self._thread is None:
            raise InvalidArgumentError("this emulator is not serving (use SotaEmulator.on_pty)")
        done = threading.Event()
        self._requests.put((action, done))
        self._wake()
        while not done.wait(_POLL_S):
            if not self._thread.is_alive():
                raise UnavailableError(
                    "the emulator's thread has stopped", component="sota-emulator"
                ) from self._error
        if self._error is not None:
            raise UnavailableError(
                "the emulator's thread failed", component="sota-emulator"
            ) from self._error

    def _open_pty(self) -> None:
        if self._master >= 0:
            return
        master, slave = os.openpty()
        # Raw mode, so \r, \x03 and friends pass through untranslated and nothing echoes.
        tty.setraw(slave)
        tty.setraw(master)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self._slave_path = os.ttyname(slave)
        self._pty_session = _Session(self)
        if self._link is not None:
            temporary = self._link.with_name(f".{self._link.name}.{os.getpid()}.tmp")
            temporary.unlink(missing_ok=True)
            temporary.symlink_to(self._slave_path)
            temporary.replace(self._link)

    def _close_pty(self) -> None:
        if self._link is not None and self._link.is_symlink():
            self._link.unlink()
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1
        self._slave_path = None
        self._pty_session = None

    def _open_listener(self, port: int) -> None:
        if not isinstance(port, int) or not 0 <= port <= 65535:
            raise InvalidArgumentError(f"tcp_port={port!r} is not in 0..65535")
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            listener.bind(("127.0.0.1", port))
            listener.listen(1)
        except OSError:
            listener.close()
            raise
        self._listener = listener

    def _close_client(self) -> None:
        if self._client is not None:
            self._client.close()
        self._client = None
        self._client_session = None

    def _close_transports(self) -> None:
        self._close_pty()
        self._close_client()
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        for fd in (self._wake_r, self._wake_w):
            if fd >= 0:
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def _serve(self) -> None:
        try:
            while not self._stop.is_set():
                readable: list[int | socket.socket] = [self._wake_r]
                if self._master >= 0:
                    readable.append(self._master)
                if self._listener is not None:
                    readable.append(self._listener)
                if self._client is not None:
                    readable.append(self._client)
                ready, _, _ = select.select(readable, [], [], _POLL_S)
                if self._wake_r in ready:
                    os.read(self._wake_r, 1024)
                    self._run_requests()
                    continue
                if self._master in ready and self._pty_session is not None:
                    self._serve_pty()
                if self._listener is not None and self._listener in ready:
                    self._accept()
                if self._client is not None and self._client in ready:
                    self._serve_client()
        except BaseException as exc:  # surfaced by _in_loop; close() still works
            self._error = exc
        finally:
            self._run_requests()

    def _run_requests(self) -> None:
        while True:
            try:
                action, done = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                action()
            except BaseException as exc:
                self._error = exc
            finally:
                done.set()

    def _serve_pty(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:
            return
        assert self._pty_session is not None
        for reply in self._pty_session.feed(data):
            self._send(self._write_pty, reply)

    def _write_pty(self, data: bytes) -> None:
        view = memoryview(data)
        while view and self._master >= 0:
            try:
                written = os.write(self._master, view)
            except (BlockingIOError, OSError):
                return  # a full or dead line loses bytes, as a real one would
            view = view[written:]

    def _accept(self) -> None:
        assert self._listener is not None
        client, _ = self._listener.accept()
        # One host at a time, like a serial line: a new connection replaces the old.
        self._close_client()
        self._client = client
        self._client_session = _Session(self)

    def _serve_client(self) -> None:
        assert self._client is not None and self._client_session is not None
        try:
            data = self._client.recv(4096)
        except OSError:
            data = b""
        if not data:
            self._close_client()
            return
        for reply in self._client_session.feed(data):
            self._send(self._write_client, reply)

    def _write_client(self, data: bytes) -> None:
        if self._client is not None:
            try:
                self._client.sendall(data)
            except OSError:
                self._close_client()

    def _send(self, write: Callable[[bytes], None], reply: Frame) -> None:
        if self.reply_delay:
            time.sleep(self.reply_delay)
        with self._lock:
            # Draw every decision each time, so a seed fixes the whole fault sequence.
            drop, noise, duplicate = self._rng.random(3)
            garbage = bytes(self._rng.integers(0, 256, int(self._rng.integers(1, 17))).tolist())
            if self._drop_next:
                self._drop_next -= 1
                self._stats.replies_dropped += 1
                return
            if drop < self.drop_replies:
                self._stats.replies_dropped += 1
                return
            data = reply.encode()
            if noise < self.noise:
                self._stats.noisy_replies += 1
                data = garbage + data
            if duplicate < self.duplicate_replies:
                self._stats.replies_duplicated += 1
                data += reply.encode()
        write(data)


_COMMANDS: Final[dict[str, Callable[[SotaEmulator, tuple[str, ...]], dict[str, object]]]] = {
    "PING": SotaEmulator._ping,
    "POSE": SotaEmulator._pose,
    "LED": SotaEmulator._led,
    "MOUTH": SotaEmulator._mouth,
    "GESTURE": SotaEmulator._gesture,
    "PLAY": SotaEmulator._play,
    "STOP": SotaEmulator._stop_sound,
    "STATE": SotaEmulator._report,
}
