"""The fleet's Redis keys, reached through redis-py (the ``fleet`` extra).

One fleet ``NAME`` uses three keys::

    speechbandit:fleet:NAME:events     a Stream: every robot's rewards, in one order
    speechbandit:fleet:NAME:robots     a Hash: robot -> its last heartbeat (JSON)
    speechbandit:fleet:NAME:snapshot   a Hash: the newest fold of the stream and the id it covers

Credentials never travel on a command line or into a log: a URL with a
password in it is refused; the user name and password come from the
environment (``SPEECHBANDIT_FLEET_USERNAME``, ``SPEECHBANDIT_FLEET_PASSWORD``)
or from a file named by ``SPEECHBANDIT_FLEET_PASSWORD_FILE`` (readable by its
owner only). ``rediss://`` URLs use TLS; ``SPEECHBANDIT_FLEET_CA`` names the
CA bundle to trust. The fleet's key, which signs and checks every stream entry
(:func:`speechbandit.fleet.events.sign`), comes from
``SPEECHBANDIT_FLEET_KEY`` or a file named by ``SPEECHBANDIT_FLEET_KEY_FILE``.
"""

from __future__ import annotations

import json
import os
import re
import stat
import urllib.parse
from collections.abc import Mapping, Sequence
from typing import Any, Final

from .._extras import require
from ..closable import Closable
from ..errors import AuthError, InvalidArgumentError, UnavailableError, _renamed

__all__ = ["FleetLink", "check_fleet_name", "redact"]

_NAME: Final = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")

# Set the snapshot only if it covers more of the stream than the one there.
_SET_SNAPSHOT: Final = """
local current = redis.call('HGET', KEYS[1], 'position')
if current then
  local cm, cs = string.match(current, '(%d+)-(%d+)')
  local nm, ns = string.match(ARGV[1], '(%d+)-(%d+)')
  cm, cs, nm, ns = tonumber(cm), tonumber(cs), tonumber(nm), tonumber(ns)
  if nm < cm or (nm == cm and ns <= cs) then return 0 end
end
redis.call('HSET', KEYS[1], 'position', ARGV[1], 'state', ARGV[2])
return 1
"""


def check_fleet_name(name: object) -> str:
    """A fleet name: letters, digits, ``.``, ``_`` and ``-``, at most 64 characters."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise InvalidArgumentError(
            f"fleet_name must be 1-64 letters, digits, '.', '_' or '-', got {name!r}"
        )
    return name


#: The shortest fleet key accepted (bytes).
MIN_KEY_BYTES: Final = 16


def redact(url: str) -> str:
    """``url`` without any user name or password, for messages and logs."""
    try:
        parts = urllib.parse.urlsplit(url)
        host = parts.hostname or ""
        port = parts.port
    except ValueError:
        return "<an unreadable URL>"
    if ":" in host:
        host = f"[{host}]"
    if port:
        host = f"{host}:{port}"
    return urllib.parse.urlunsplit((parts.scheme, host, parts.path, "", ""))


def _check_url(url: object) -> str:
    if not isinstance(url, str):
        raise InvalidArgumentError(f"fleet must be a redis:// or rediss:// URL, got {url!r}")
    shape = "redis://HOST:PORT/DB or rediss://HOST:PORT/DB (an IPv6 host in brackets: [::1])"
    try:
        parts = urllib.parse.urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise InvalidArgumentError(f"fleet URL does not read as {shape}: {exc}") from None
    if parts.scheme not in ("redis", "rediss") or not parts.hostname:
        raise InvalidArgumentError(f"fleet must be a {shape} URL, got {redact(url)!r}")
    if port == 0:
        raise InvalidArgumentError(f"fleet URL {redact(url)!r}: port 0 is not a port")
    if parts.path not in ("", "/") and not re.fullmatch(r"/[0-9]{1,5}", parts.path):
        raise InvalidArgumentError(
            f"fleet URL {redact(url)!r}: the path must be a database number (/0), "
            f"got {parts.path[:20]!r}"
        )
    if parts.password is not None or parts.username is not None:
        raise InvalidArgumentError(
            "the fleet URL must not hold credentials (they would show in process lists and "
            "logs): set SPEECHBANDIT_FLEET_USERNAME and SPEECHBANDIT_FLEET_PASSWORD (or "
            "SPEECHBANDIT_FLEET_PASSWORD_FILE) instead"
        )
    if parts.query:
        raise InvalidArgumentError("the fleet URL takes no query options")
    return url


def _secret_file(variable: str, path: str) -> str:
    """The text of a secret file, refused if anyone but its owner may read or change it."""
    try:
        with open(path, encoding="utf-8") as file:
            mode = os.fstat(file.fileno()).st_mode
            if mode & (stat.S_IRWXG | stat.S_IRWXO):
                raise InvalidArgumentError(
                    f"{variable} names a file others may read (mode {stat.S_IMODE(mode):o}): "
                    f"make it readable by its owner only (chmod 600 {path})"
                )
            return file.read().strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidArgumentError(f"{variable} cannot be read: {exc.__class__.__name__}") from None


def _credentials(environ: Mapping[str, str]) -> dict[str, str]:
    found: dict[str, str] = {}
    if environ.get("SPEECHBANDIT_FLEET_USERNAME"):
        found["username"] = environ["SPEECHBANDIT_FLEET_USERNAME"]
    password = environ.get("SPEECHBANDIT_FLEET_PASSWORD")
    path = environ.get("SPEECHBANDIT_FLEET_PASSWORD_FILE")
    if path:
        password = _secret_file("SPEECHBANDIT_FLEET_PASSWORD_FILE", path)
    if password:
        found["password"] = password
    return found


def fleet_key(environ: Mapping[str, str] | None = None) -> bytes | None:
    """The fleet's signing key from the environment, or None if none is set.

    ``SPEECHBANDIT_FLEET_KEY`` (the key's text) or ``SPEECHBANDIT_FLEET_KEY_FILE``
    (a file readable by its owner only); at least :data:`MIN_KEY_BYTES` bytes.
    """
    environ = os.environ if environ is None else environ
    text = environ.get("SPEECHBANDIT_FLEET_KEY")
    path = environ.get("SPEECHBANDIT_FLEET_KEY_FILE")
    if path:
        text = _secret_file("SPEECHBANDIT_FLEET_KEY_FILE", path)
    if not text:
        return None
    key = text.encode("utf-8")
    if len(key) < MIN_KEY_BYTES:
        raise InvalidArgumentError(
            f"the fleet key must be at least {MIN_KEY_BYTES} bytes (say, the output of "
            "`openssl rand -hex 32`)"
        )
    return key


class FleetLink(Closable):
    """One robot's connection to a fleet's keys on Redis.

    Parameters
    ----------
    url : str
        ``redis://HOST:PORT/DB`` or ``rediss://...``, without credentials.
    fleet_name : str
        The fleet (one mall floor, say); robots of one fleet share a policy.
    timeout : float
        Seconds before a Redis call counts as unreachable.
    environ : mapping, optional
        Where credentials are read from (``os.environ`` by default).
    """

    def __init__(
        self,
        url: str,
        fleet_name: str,
        *,
        timeout: float = 0.5,
        environ: Mapping[str, str] | None = None,
    ) -> None:
        self.url = _check_url(url)
        self.fleet_name = check_fleet_name(fleet_name)
        self._redis = require("redis", "fleet")
        self._timeout = timeout
        env = os.environ if environ is None else environ
        options: dict[str, Any] = {
            "socket_timeout": timeout,
            "socket_connect_timeout": timeout,
            "decode_responses": False,
            **_credentials(env),
        }
        #: The fleet's signing key (None: entries are neither signed nor checked).
        self.key = fleet_key(env)
        ca = env.get("SPEECHBANDIT_FLEET_CA")
        if ca:
            if not url.startswith("rediss://"):
                raise InvalidArgumentError(
                    f"SPEECHBANDIT_FLEET_CA is set but {redact(url)!r} is not TLS: "
                    "use a rediss:// URL (or unset SPEECHBANDIT_FLEET_CA)"
                )
            if not os.path.isfile(ca):
                raise InvalidArgumentError(
                    f"SPEECHBANDIT_FLEET_CA names {ca!r}, which is not a readable file"
                )
            options["ssl_ca_certs"] = ca
        try:
            self._client = self._redis.Redis.from_url(url, **options)
        except ValueError as exc:
            raise InvalidArgumentError(f"fleet URL {redact(url)!r}: {exc}") from None
        prefix = f"speechbandit:fleet:{self.fleet_name}"
        self.stream, self.robots, self.snapshot_key = (
            f"{prefix}:events",
            f"{prefix}:robots",
            f"{prefix}:snapshot",
        )
        self._set_snapshot = self._client.register_script(_SET_SNAPSHOT)
        self.unreadable_heartbeats = 0

    def __repr__(self) -> str:
        return f"FleetLink({redact(self.url)!r}, fleet_name={self.fleet_name!r})"

    def _call(self, method: str, *args: Any, **kwargs: Any) -> Any:
        errors = self._redis.exceptions
        try:
            return getattr(self._client, method)(*args, **kwargs)
        except (errors.AuthenticationError, errors.NoPermissionError) as exc:
            raise AuthError(
                f"{redact(self.url)}: {exc.__class__.__name__}", component="fleet"
            ) from None
        except errors.ResponseError as exc:
            if "NOAUTH" in str(exc) or "WRONGPASS" in str(exc) or "NOPERM" in str(exc):
                raise AuthError(f"{redact(self.url)}: {str(exc)[:80]}", component="fleet") from None
            if "WRONGTYPE" in str(exc):
                raise UnavailableError(
                    f"{redact(self.url)}: a key of fleet {self.fleet_name!r} holds another kind "
                    f"of value than the fleet keeps there (another program uses "
                    f"speechbandit:fleet:{self.fleet_name}:*?): {str(exc)[:80]}",
                    component="fleet",
                ) from None
            raise UnavailableError(
                f"{redact(self.url)}: {str(exc)[:120]}", component="fleet"
            ) from None
        except (errors.ConnectionError, errors.TimeoutError, OSError) as exc:
            if "certificate" in str(exc).lower() or "ssl" in type(exc.__cause__).__name__.lower():
                raise AuthError(
                    f"{redact(self.url)}: TLS refused ({str(exc)[:120]}); "
                    "SPEECHBANDIT_FLEET_CA names the CA bundle to trust",
                    component="fleet",
                ) from None
            raise UnavailableError(
                f"{redact(self.url)} is unreachable: {exc.__class__.__name__}", component="fleet"
            ) from None

    def ping(self) -> None:
        """Check that Redis answers (and accepts the credentials)."""
        self._call("ping")

    def check(self) -> None:
        """:meth:`ping`, telling a scheme or TLS mistake from a server that is down.

        A server that accepts the connection and then speaks another protocol
        (``redis://`` to a TLS port, ``rediss://`` to a plain one) is an
        :class:`~speechbandit.errors.InvalidArgumentError` naming the cause;
        a server that cannot be reached is :class:`UnavailableError`.
        """
        try:
            self._call("ping")
        except UnavailableError:
            spoken = self._probe()
            tls = self.url.startswith("rediss://")
            if tls and spoken == "plain":
                raise InvalidArgumentError(
                    f"{redact(self.url)} does not speak TLS (a plain Redis port answered): "
                    "use redis:// for it, or the server's TLS port"
                ) from None
            if not tls and spoken == "tls":
                raise InvalidArgumentError(
                    f"{redact(self.url)} is a TLS port (it answered a TLS handshake): use rediss://"
                ) from None
            raise

    def _probe(self) -> str | None:
        """What the server's port speaks: "plain" Redis, "tls", or None (no answer)."""
        import socket
        import ssl

        parts = urllib.parse.urlsplit(self.url)
        address = (parts.hostname or "", parts.port or 6379)
        try:
            sock = socket.create_connection(address, timeout=self._timeout)
        except OSError:
            return None
        with sock:
            try:
                if self.url.startswith("rediss://"):
                    sock.sendall(b"PING\r\n")
                    reply = sock.recv(16)
                    return "plain" if reply[:1] in (b"+", b"-") else None
                context = ssl.create_default_context()
                context.check_hostname = False
                context.verify_mode = ssl.CERT_NONE
                with context.wrap_socket(sock, server_hostname=address[0]):
                    return "tls"
            except (OSError, ssl.SSLError):
                return None

    def server_id(self) -> str:
        """The Redis server's run id (it changes when the server restarts)."""
        info = self._call("info", "server")
        return str(info.get("run_id", ""))

    def publish(self, entries: Sequence[Mapping[str, str]]) -> list[str]:
        """Append ``entries`` to the stream in order, in one round trip; their ids."""
        if not entries:
            return []
        errors = self._redis.exceptions
        try:
            pipe = self._client.pipeline(transaction=False)
            for fields in entries:
                pipe.xadd(self.stream, dict(fields))
            ids = pipe.execute()
        except (errors.AuthenticationError, errors.NoPermissionError) as exc:
            raise AuthError(
                f"{redact(self.url)}: {exc.__class__.__name__}", component="fleet"
            ) from None
        except errors.ResponseError as exc:
            if "NOAUTH" in str(exc) or "WRONGPASS" in str(exc) or "NOPERM" in str(exc):
                raise AuthError(f"{redact(self.url)}: {str(exc)[:80]}", component="fleet") from None
            raise UnavailableError(
                f"{redact(self.url)}: {str(exc)[:120]}", component="fleet"
            ) from None
        except (errors.ConnectionError, errors.TimeoutError, OSError) as exc:
            raise UnavailableError(
                f"{redact(self.url)} is unreachable: {exc.__class__.__name__}", component="fleet"
            ) from None
        return [i.decode() if isinstance(i, bytes) else str(i) for i in ids]

    def read(
        self, after: str, *, count: int = 1000, block: float | None = None
    ) -> list[tuple[str, dict[bytes, bytes]]]:
        """Entries after stream id ``after``, oldest first (waiting up to ``block`` seconds)."""
        ms = None if block is None else max(1, int(block * 1000))
        reply = self._call("xread", {self.stream: after}, count=count, block=ms)
        if not reply:
            return []
        _, entries = reply[0]
        return [(i.decode() if isinstance(i, bytes) else str(i), fields) for i, fields in entries]

    def first_id(self) -> str | None:
        """The id of the oldest entry kept, or None for an empty or missing stream."""
        reply = self._call("xrange", self.stream, "-", "+", count=1)
        return reply[0][0].decode() if reply else None

    def last_id(self) -> str | None:
        """The id of the newest entry, or None for an empty or missing stream."""
        reply = self._call("xrevrange", self.stream, "+", "-", count=1)
        return reply[0][0].decode() if reply else None

    def length(self) -> int:
        """How many entries the stream keeps."""
        return int(self._call("xlen", self.stream))

    def heartbeat(self, robot: str, info: Mapping[str, Any]) -> None:
        """Record this robot's status for ``speechbandit fleet status``."""
        self._call("hset", self.robots, robot, json.dumps(dict(info), sort_keys=True))

    def heartbeats(self) -> dict[str, Any]:
        """Every robot's last heartbeat as JSON read it (those that do not parse are counted).

        :attr:`unreadable_heartbeats` says how many were left out this call.
        """
        found: dict[str, Any] = {}
        self.unreadable_heartbeats = 0
        for key, value in (self._call("hgetall", self.robots) or {}).items():
            try:
                found[key.decode("utf-8")] = json.loads(value)
            except (ValueError, RecursionError):
                self.unreadable_heartbeats += 1
        return found

    def fleets(self, limit: int = 100) -> list[str]:
        """The names of the fleets on this server (those with a stream or heartbeats), sorted."""
        names: set[str] = set()
        for suffix in ("events", "robots"):
            cursor = 0
            while len(names) < limit:
                cursor, keys = self._call(
                    "scan", cursor, match=f"speechbandit:fleet:*:{suffix}", count=500
                )
                for key in keys:
                    text = key.decode("utf-8", "replace")
                    names.add(text[len("speechbandit:fleet:") : -len(suffix) - 1])
                if not cursor:
                    break
        return sorted(names)[:limit]

    def count_after(self, position: str, limit: int) -> int:
        """How many stream entries come after ``position``, counted up to ``limit``."""
        if not re.fullmatch(r"[0-9]{1,20}-[0-9]{1,20}", position):
            return 0
        reply = self._call("xrange", self.stream, f"({position}", "+", count=limit)
        return len(reply or [])

    def put_snapshot(self, snapshot: Mapping[str, Any]) -> bool:
        """Store ``snapshot`` unless the one there covers as much; whether it was stored."""
        text = json.dumps(dict(snapshot), separators=(",", ":"), allow_nan=False)
        errors = self._redis.exceptions
        try:
            return bool(
                self._set_snapshot(keys=[self.snapshot_key], args=[snapshot["position"], text])
            )
        except (errors.ConnectionError, errors.TimeoutError, OSError) as exc:
            raise UnavailableError(
                f"{redact(self.url)} is unreachable: {exc.__class__.__name__}", component="fleet"
            ) from None

    def get_snapshot(self) -> dict[str, Any] | None:
        """The newest snapshot, or None if there is none (or it does not read)."""
        text = self._call("hget", self.snapshot_key, "state")
        if text is None:
            return None
        try:
            value = json.loads(text)
        except ValueError:
            return None
        return value if isinstance(value, dict) else None

    def trim(self, covered: str) -> int:
        """Drop the entries at or before ``covered`` that a snapshot covers; how many went."""
        ms, _, seq = covered.partition("-")
        return int(
            self._call("xtrim", self.stream, minid=f"{ms}-{int(seq) + 1}", approximate=False)
        )

    def close(self) -> None:
        """Close the connection pool."""
        self._client.close()


__getattr__ = _renamed(__name__, "FleetAuthError", "FleetUnavailableError")
