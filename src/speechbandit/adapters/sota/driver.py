"""The host side: :class:`SotaDriver` drives a Sota bridge over any pyserial port."""

from __future__ import annotations

import re
import threading
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Final, Literal, Protocol, TypeVar

import attrs

from ..._extras import require
from ...checks import number
from ...closable import Closable
from .axes import (
    AXES,
    AXIS_RANGES,
    check_angles,
    check_color,
    check_duration,
    check_level,
    from_tenths,
)
from .errors import (
    SotaArgumentError,
    SotaClosedError,
    SotaCommandError,
    SotaDroppedWarning,
    SotaError,
    SotaLinkError,
    SotaProtocolError,
    SotaTimeoutError,
    SotaVersionError,
    UnknownGestureError,
)
from .gestures import GESTURES, WORD_GESTURES, Gesture, _mirror_name, gestures_for
from .protocol import (
    MAX_SEQ,
    PROTOCOL_VERSION,
    ErrorCode,
    Frame,
    FrameDecoder,
    encode_color,
    encode_pose,
    parse_fields,
)

__all__ = ["DriverStats", "SerialPort", "SotaDriver", "SotaState"]

OnFailure = Literal["raise", "drop"]
_T = TypeVar("_T")

#: How the driver introduces itself in the handshake.
CLIENT_NAME: Final = "speechbandit/0.1.0"


class SerialPort(Protocol):
    """The part of :class:`serial.Serial` the driver uses (any pyserial port has it)."""

    @property
    def port(self) -> str | None: ...
    @property
    def is_open(self) -> bool: ...
    @property
    def timeout(self) -> float | None: ...
    @property
    def in_waiting(self) -> int: ...
    def open(self) -> None: ...
    def close(self) -> None: ...
    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes, /) -> int | None: ...


@attrs.define(frozen=True)
class SotaState:
    """The robot's state as its bridge reports it (``STATE``)."""

    #: Target angle of each axis, degrees.
    pose: Mapping[str, float]
    left_eye: tuple[int, int, int]
    right_eye: tuple[int, int, int]
    mouth: int
    #: The sound playing, or None.
    sound: str | None
    #: How many gestures the robot has played since it started.
    gestures_played: int
    last_gesture: str | None
    #: Motions (poses, gestures) queued or playing.
    motions_queued: int


@attrs.define
class DriverStats:
    """Counters of the driver's work on the line."""

    #: Commands acknowledged (OK or ERR).
    commands: int = 0
    #: Frames sent again because no reply came in time.
    resends: int = 0
    #: Commands given up after every resend.
    timeouts: int = 0
    #: Replies to an earlier sequence number (late or duplicated), ignored.
    stale_replies: int = 0
    #: Lines dropped for garbage or a bad CRC.
    rejected_lines: int = 0
    #: Times the port was opened and the handshake tried.
    connect_attempts: int = 0
    #: Successful handshakes.
    connects: int = 0
    #: Commands dropped with a warning (``on_failure="drop"``).
    dropped: int = 0


_POSITIVE = number(low=0, low_open=True, error=SotaArgumentError)
_RETRIES = number(integer=True, low=0, high=100, error=SotaArgumentError)
_BAUDRATE = number(integer=True, low=1, high=10_000_000, error=SotaArgumentError)


def _positive(name: str, value: object) -> float:
    return _POSITIVE(name, value)


class SotaDriver(Closable):
    """Drives a Sota robot through its bridge (docs/sota-protocol.md) over a serial port.

    Every command is checked before it is sent, framed with a sequence number
    and a CRC, and resent with the same sequence number until the bridge
    answers or ``retries`` resends have timed out. A timeout, or a port that
    vanishes, disconnects the driver; later calls reconnect (reopen the port,
    repeat the handshake) no more often than an exponential backoff allows, so
    a dead robot costs a call microseconds, not seconds.

    Parameters
    ----------
    port
        A pyserial port (open or not) with a finite positive ``timeout``: how
        long to wait for each reply. The driver owns it and closes it.
        :meth:`open` builds one from a URL.
    retries
        Resends after the first try before a command times out.
    on_failure
        ``"raise"``: a failing robot raises a :class:`SotaError` subclass.
        ``"drop"``: the command is dropped with a :class:`SotaDroppedWarning`
        and the call returns ``False`` (``None`` for :meth:`ping` and
        :meth:`state`), so the learning loop goes on. Bad arguments, a closed
        driver and a protocol version mismatch raise in both modes.
    reconnect_delay, max_reconnect_delay
        The first wait before reconnecting, doubled after every failed
        attempt up to the maximum (seconds).
    gestures
        The gesture library :meth:`gesture` plays from.
    word_gestures
        The (phrase, gesture) table :meth:`say_gestures` reads.

    Examples
    --------
    >>> from speechbandit.adapters.sota import SotaDriver, SotaEmulator
    >>> with SotaEmulator.on_pty() as robot, SotaDriver.open(robot.port) as sota:
    ...     sota.pose(duration_ms=500, HEAD_Y=30, R_SHOULDER=0)
    ...     sota.say_gestures("The toilets are on your left.")
    ...     sota.state().pose["HEAD_Y"]
    True
    ['point_right']
    0.0
    """

    def __init__(
        self,
        port: SerialPort,
        *,
        retries: int = 2,
        on_failure: OnFailure = "raise",
        reconnect_delay: float = 0.5,
        max_reconnect_delay: float = 10.0,
        gestures: Mapping[str, Gesture] = GESTURES,
        word_gestures: Sequence[tuple[str, str]] = WORD_GESTURES,
    ) -> None:
        retries = int(_RETRIES("retries", retries))
        if on_failure not in ("raise", "drop"):
            raise SotaArgumentError(f"on_failure={on_failure!r} is not 'raise' or 'drop'")
        self._timeout = _positive("port.timeout", getattr(port, "timeout", None))
        self.reconnect_delay = _positive("reconnect_delay", reconnect_delay)
        self.max_reconnect_delay = _positive("max_reconnect_delay", max_reconnect_delay)
        if self.max_reconnect_delay < self.reconnect_delay:
            raise SotaArgumentError("max_reconnect_delay must be at least reconnect_delay")
        for name, gesture in gestures.items():
            if not isinstance(gesture, Gesture) or gesture.name != name:
                raise SotaArgumentError(f"gestures[{name!r}] is not a Gesture named {name!r}")
        gestures_for("", word_gestures)  # validates the table's shape
        # say_gestures mirrors left and right, so both sides must be in the library.
        named = {g for _, g in word_gestures}
        named |= {_mirror_name(g) for g in named}
        unknown = sorted(named - set(gestures))
        if unknown:
            raise UnknownGestureError(
                f"the word table needs gestures missing from the library: {unknown}"
            )
        self.retries = retries
        self.on_failure: OnFailure = on_failure
        self.gestures = dict(gestures)
        self.word_gestures = tuple(word_gestures)
        self._port = port
        self._lock = threading.RLock()
        self._decoder = FrameDecoder()
        self._seq = 0
        self._connected = False
        self._closed = False
        self._delay = self.reconnect_delay
        self._next_attempt = 0.0
        self._last_error: BaseException | None = None
        self._stats = DriverStats()
        self._bridge: str | None = None
        self._write_timeout_error: type[BaseException] = require(
            "serial", "serial"
        ).SerialTimeoutException
        with self._lock:
            try:
                self._guarded("connect", self._connect)
            except BaseException:
                self._close_port()
                raise

    @classmethod
    def open(
        cls,
        url: str,
        *,
        baudrate: int = 115200,
        timeout: float = 0.25,
        write_timeout: float | None = None,
        exclusive: bool = True,
        **options: Any,
    ) -> SotaDriver:
        """Open a pyserial URL and shake hands with the bridge on it.

        Parameters
        ----------
        url
            A device path (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``) or any
            pyserial URL (``socket://host:port``, ``rfc2217://...``, ``loop://``).
        baudrate
            Ignored by ``socket://`` and ``loop://``.
        timeout, write_timeout
            Seconds to wait for a reply, and for a write to drain
            (``write_timeout`` defaults to ``timeout``).
        exclusive
            Lock a device path (``flock``) so no second program drives the
            robot; URLs other than device paths are not lockable and ignore it.
        **options
            Passed to :class:`SotaDriver`.

        Raises
        ------
        MissingExtraError
            pyserial is not installed (``pip install 'speechbandit[serial]'``).
        SotaLinkError, SotaProtocolError
            The port cannot be opened or the bridge does not answer
            (``on_failure="raise"`` only; with ``"drop"`` the driver warns and
            keeps reconnecting).
        SotaVersionError
            The bridge speaks another protocol version.
        """
        serial = require("serial", "serial")
        if not isinstance(url, str) or not url.strip():
            raise SotaArgumentError(f"url={url!r} is not a device path or pyserial URL")
        baudrate = int(_BAUDRATE("baudrate", baudrate))
        timeout = _positive("timeout", timeout)
        write_timeout = timeout if write_timeout is None else write_timeout
        write_timeout = _positive("write_timeout", write_timeout)
        settings: dict[str, Any] = {
            "baudrate": baudrate,
            "timeout": timeout,
            "write_timeout": write_timeout,
            "do_not_open": True,
        }
        if "://" not in url:
            settings["exclusive"] = bool(exclusive)  # only posix device ports support flock
        try:
            port = serial.serial_for_url(url, **settings)
        except ValueError as exc:
            raise SotaArgumentError(f"cannot use {url!r}: {exc}") from exc
        except OSError as exc:
            raise SotaLinkError(f"cannot open {url!r}: {exc}") from exc
        return cls(port, **options)

    # -- lifecycle ------------------------------------------------------------

    def close(self) -> None:
        """Close the port (idempotent); later calls raise :class:`SotaClosedError`."""
        with self._lock:
            self._closed = True
            self._connected = False
            self._close_port()

    def __repr__(self) -> str:
        status = "closed" if self._closed else "connected" if self._connected else "disconnected"
        return f"SotaDriver(port={self._port.port!r}, {status})"

    @property
    def connected(self) -> bool:
        """Whether the port is open and the last handshake succeeded."""
        return self._connected

    @property
    def next_reconnect_in(self) -> float:
        """Seconds until a call may try to reconnect (0 when connected or due)."""
        if self._connected:
            return 0.0
        return max(0.0, self._next_attempt - time.monotonic())

    @property
    def bridge(self) -> str | None:
        """The bridge's name and version from the last handshake."""
        return self._bridge

    @property
    def stats(self) -> DriverStats:
        """A copy of the driver's counters."""
        with self._lock:
            return attrs.evolve(self._stats)

    def reconnect(self) -> bool:
        """Reconnect now, whatever the backoff says; True if the handshake succeeded."""
        with self._lock:
            self._check_open()
            self._connected = False
            return self._guarded("reconnect", self._connect) is not None

    # -- commands -------------------------------------------------------------

    def ping(self) -> float | None:
        """Round-trip time to the bridge in seconds (None if dropped)."""
        start = time.perf_counter()
        if self._command("ping", "PING", ()) is None:
            return None
        return time.perf_counter() - start

    @property
    def axes(self) -> Mapping[str, tuple[float, float]]:
        """The servo axes and their ranges in degrees (:data:`~.axes.AXIS_RANGES`)."""
        return AXIS_RANGES

    def pose(self, *, duration_ms: int, **angles: float) -> bool:
        """Move the given axes (degrees, see :data:`~.axes.AXIS_RANGES`) over ``duration_ms``.

        Raises
        ------
        SotaArgumentError
            An unknown axis, NaN, an angle out of range or a bad duration;
            nothing is sent.
        """
        args = encode_pose(check_duration(duration_ms), check_angles(angles))
        return self._command("pose", "POSE", args) is not None

    def leds(
        self,
        color: tuple[int, int, int] | None = None,
        *,
        left: tuple[int, int, int] | None = None,
        right: tuple[int, int, int] | None = None,
    ) -> bool:
        """Set the eye LEDs: ``color`` for both eyes, or ``left``/``right`` (r, g, b in 0..255)."""
        if color is not None:
            left = color if left is None else left
            right = color if right is None else right
        args = []
        if left is not None:
            args.append("L=" + encode_color(check_color("left", left)))
        if right is not None:
            args.append("R=" + encode_color(check_color("right", right)))
        if not args:
            raise SotaArgumentError("leds() needs a color, left= or right=")
        return self._command("leds", "LED", tuple(args)) is not None

    def mouth(self, level: int) -> bool:
        """Set the mouth LED's brightness, 0..255."""
        return self._command("mouth", "MOUTH", (str(check_level("level", level)),)) is not None

    def gesture(self, name: str) -> bool:
        """Queue a gesture from the library by name.

        Raises
        ------
        UnknownGestureError
            ``name`` is not in the library; nothing is sent.
        """
        if not isinstance(name, str) or name not in self.gestures:
            raise UnknownGestureError(
                f"unknown gesture {name!r}; the gestures are {', '.join(sorted(self.gestures))}"
            )
        return (
            self._command(f"gesture {name}", "GESTURE", self.gestures[name].wire_args()) is not None
        )

    def say_gestures(self, text: str, *, limit: int = 3) -> list[str]:
        """Queue the gestures the words of ``text`` call for; returns those the robot accepted."""
        played = []
        for name in gestures_for(text, self.word_gestures, limit=limit):
            if self.gesture(name):
                played.append(name)
        return played

    def play(self, sound: str) -> bool:
        """Start playing a sound file on the robot, by name."""
        if not isinstance(sound, str):
            raise SotaArgumentError(f"sound={sound!r} is not a string")
        try:
            frame = Frame(0, "PLAY", (sound,))
        except ValueError as exc:
            raise SotaArgumentError(f"sound={sound!r}: {exc}") from exc
        return self._command(f"play {sound}", "PLAY", frame.args) is not None

    def stop(self) -> bool:
        """Stop the sound and every motion, and clear the motion queue."""
        return self._command("stop", "STOP", ()) is not None

    def state(self) -> SotaState | None:
        """The robot's state (None if dropped)."""
        reply = self._command("state", "STATE", ())
        if reply is None:
            return None
        try:
            return _parse_state(parse_fields(reply.args))
        except (KeyError, ValueError) as exc:
            raise SotaProtocolError(f"malformed STATE reply {reply.encode()!r}: {exc}") from exc

    # -- the link -------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise SotaClosedError("the driver is closed")

    def _command(self, what: str, verb: str, args: tuple[str, ...]) -> Frame | None:
        with self._lock:
            self._check_open()
            return self._guarded(what, lambda: self._request(verb, args))

    def _guarded(self, what: str, action: Callable[[], _T]) -> _T | None:
        """Run ``action``; under on_failure='drop' turn a robot failure into a warning."""
        try:
            return action()
        except SotaVersionError:
            raise
        except SotaError as exc:
            if self.on_failure == "raise":
                raise
            self._stats.dropped += 1
            warnings.warn(f"Sota: dropped {what}: {exc}", SotaDroppedWarning, stacklevel=4)
            return None

    def _request(self, verb: str, args: tuple[str, ...]) -> Frame:
        if not self._connected:
            now = time.monotonic()
            if now < self._next_attempt:
                raise SotaLinkError(
                    f"not connected to {self._port.port!r}; next attempt in"
                    f" {self._next_attempt - now:.2f} s (last error: {self._last_error})"
                )
            self._connect()
        try:
            return self._exchange(verb, args)
        except (SotaLinkError, SotaProtocolError) as exc:
            self._disconnect(exc)
            raise

    def _connect(self) -> Frame:
        self._stats.connect_attempts += 1
        try:
            if not self._port.is_open:
                self._port.open()
        except ValueError as exc:  # pyserial checks a URL's host, port and options only here
            self._disconnect(exc)
            raise SotaArgumentError(f"cannot use {self._port.port!r}: {exc}") from exc
        except OSError as exc:
            self._disconnect(exc)
            raise SotaLinkError(f"cannot open {self._port.port!r}: {exc}") from exc
        try:
            self._decoder = FrameDecoder()
            reply = self._exchange("HELLO", (str(PROTOCOL_VERSION), CLIENT_NAME))
            fields = parse_fields(reply.args)
            if fields.get("PROTO") != str(PROTOCOL_VERSION):
                raise SotaVersionError(
                    f"the bridge on {self._port.port!r} answered HELLO with protocol"
                    f" {fields.get('PROTO')!r}; this driver speaks {PROTOCOL_VERSION}"
                )
        except SotaCommandError as exc:
            self._disconnect(exc)
            if exc.code == ErrorCode.VERSION:
                raise SotaVersionError(
                    f"protocol version mismatch on {self._port.port!r}: {exc.detail}; this driver"
                    f" speaks {PROTOCOL_VERSION}, update the bridge or speechbandit"
                ) from exc
            raise SotaProtocolError(f"the bridge refused the handshake: {exc}") from exc
        except ValueError as exc:  # malformed HELLO fields
            self._disconnect(exc)
            raise SotaProtocolError(f"handshake on {self._port.port!r} failed: {exc}") from exc
        except SotaError as exc:
            self._disconnect(exc)
            raise
        self._connected = True
        self._delay = self.reconnect_delay
        self._last_error = None
        self._bridge = fields.get("BRIDGE")
        self._stats.connects += 1
        return reply

    def _disconnect(self, error: BaseException) -> None:
        """Forget the connection and schedule the next attempt after the backoff."""
        if isinstance(error, SotaLinkError | OSError):
            self._close_port()
        self._connected = False
        self._last_error = error
        self._next_attempt = time.monotonic() + self._delay
        self._delay = min(self._delay * 2, self.max_reconnect_delay)

    def _close_port(self) -> None:
        try:
            self._port.close()
        except OSError:
            pass  # closing a port that already vanished

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) % (MAX_SEQ + 1)
        return self._seq

    def _exchange(self, verb: str, args: tuple[str, ...]) -> Frame:
        seq = self._next_seq()
        data = Frame(seq, verb, args).encode()
        for attempt in range(self.retries + 1):
            if attempt:
                self._stats.resends += 1
            try:
                self._port.write(data)
                reply = self._await(seq)
            except OSError as exc:
                if isinstance(exc, self._write_timeout_error):
                    continue  # the line is congested: count it as a lost attempt
                raise SotaLinkError(f"{self._port.port!r} failed: {exc}") from exc
            if reply is None:
                continue
            self._stats.commands += 1
            if reply.verb == "ERR":
                try:
                    code, message = reply.error()
                except ValueError as exc:
                    raise SotaProtocolError(str(exc)) from exc
                raise SotaCommandError(code, message)
            return reply
        self._stats.timeouts += 1
        raise SotaTimeoutError(
            f"no reply from {self._port.port!r} to {verb} after {self.retries + 1} tries"
            f" of {self._timeout:g} s"
        )

    def _await(self, seq: int) -> Frame | None:
        """The reply to ``seq``, or None when none came within the timeout."""
        deadline = time.monotonic() + self._timeout
        while True:
            chunk = self._port.read(1)
            if chunk:
                waiting = self._port.in_waiting
                if waiting:
                    chunk += self._port.read(waiting)
                before = self._decoder.rejected
                frames = self._decoder.feed(chunk)
                self._stats.rejected_lines += self._decoder.rejected - before
                reply = None
                for frame in frames:
                    if frame.seq != seq or reply is not None:
                        self._stats.stale_replies += 1
                    elif not frame.is_reply:
                        raise SotaProtocolError(
                            f"{self._port.port!r} echoes the host's own frames (loop:// or a"
                            " terminal with echo on); a Sota bridge must answer them"
                        )
                    else:
                        reply = frame
                if reply is not None:
                    return reply
            if not chunk or time.monotonic() >= deadline:
                return None


def _parse_state(fields: Mapping[str, str]) -> SotaState:
    """A STATE reply read strictly: every angle within its axis, levels 0..255, sane counts."""

    def whole(text: str, low: int, high: int, what: str) -> int:
        if not re.fullmatch(r"-?[0-9]{1,12}", text):
            raise ValueError(f"{what}={text[:20]!r} is not a whole number")
        value = int(text)
        if not low <= value <= high:
            raise ValueError(f"{what}={value} is outside {low}..{high}")
        return value

    def color(text: str) -> tuple[int, int, int]:
        red, green, blue = (whole(c, 0, 255, "colour") for c in text.split(","))
        return red, green, blue

    def angle(axis: str) -> int:
        low, high = AXIS_RANGES[axis]
        # A servo may report a tenth or two past its commanded limit.
        return whole(fields[axis], int(low * 10) - 20, int(high * 10) + 20, axis)

    def optional(text: str) -> str | None:
        return None if text == "-" else text

    return SotaState(
        pose=from_tenths({axis: angle(axis) for axis in AXES}),
        left_eye=color(fields["L"]),
        right_eye=color(fields["R"]),
        mouth=whole(fields["MOUTH"], 0, 255, "MOUTH"),
        sound=optional(fields["SOUND"]),
        gestures_played=whole(fields["GESTURES"], 0, 10**12, "GESTURES"),
        last_gesture=optional(fields["LAST"]),
        motions_queued=whole(fields["QUEUE"], 0, 10**6, "QUEUE"),
    )
