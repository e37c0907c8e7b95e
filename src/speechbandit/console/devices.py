"""Devices and observers allowed into the console, each with its own token, stored hashed.

A token is 256 random bits (``secrets.token_urlsafe(32)``), shown once when
the device is added; the device file keeps only its SHA-256 (a salt or a
slow hash adds nothing against a 256-bit random secret). The file, next to
the store (``<store>.console.json``, mode 0600), also holds the key that
signs session cookies. Every change is written atomically (a temporary file,
``fsync``, ``os.replace``) under an exclusive ``flock``, so ``add-device``
can run while the console serves: the console rereads the file when it
changes.

Examples
--------
>>> import tempfile, pathlib
>>> registry = DeviceRegistry(pathlib.Path(tempfile.mkdtemp()) / "mall.db.console.json")
>>> token = registry.add("entrance", "tablet")
>>> registry.authenticate(token).name, registry.authenticate("wrong" * 9)
('entrance', None)
>>> [(d.name, d.role) for d in registry.devices()]
[('entrance', 'tablet')]
"""

from __future__ import annotations

import fcntl
import hashlib
import hmac
import json
import os
import re
import secrets
import tempfile
import threading
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final, Literal

import attrs

from ..errors import InvalidArgumentError, InvalidDataError

__all__ = ["ROLES", "Device", "DeviceRegistry", "Role", "registry_path"]

Role = Literal["tablet", "observer", "operator"]

#: The roles a device can have: the rating tablet, an observer who votes, the operator.
ROLES: Final[tuple[Role, ...]] = ("tablet", "observer", "operator")

_VERSION: Final = 1
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,39}")
_TOKEN = re.compile(r"[A-Za-z0-9_-]{20,100}")


def registry_path(store: str | os.PathLike[str]) -> Path:
    """The device file that belongs to a store: ``<store>.console.json``.

    Examples
    --------
    >>> registry_path("runs/mall.db").name
    'mall.db.console.json'
    """
    path = Path(store)
    return path.with_name(path.name + ".console.json")


@attrs.frozen
class Device:
    """One device or observer: its name, role, token hash and when it was added."""

    name: str
    role: Role
    token_hash: str = attrs.field(repr=False)
    epoch: str = attrs.field(repr=False)
    created: str


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode("ascii")).hexdigest()


def check_name(name: object) -> str:
    """``name`` if it is a valid device name (letters, digits, ``_``, ``-``; up to 40)."""
    if not isinstance(name, str) or _NAME.fullmatch(name) is None:
        raise InvalidArgumentError(
            "a device name is 1-40 letters, digits, '_' or '-', starting with a letter or "
            f"digit; got {name!r}"
        )
    return name


def check_role(role: object) -> Role:
    """``role`` if it is one of :data:`ROLES`."""
    for known in ROLES:
        if role == known:
            return known
    raise InvalidArgumentError(f"a role is one of {', '.join(ROLES)}; got {role!r}")


class DeviceRegistry:
    """The console's devices, kept in a JSON file; thread-safe.

    Parameters
    ----------
    path : path
        The device file (see :func:`registry_path`). Created, with a new
        signing key, on the first write or when ``create`` is true.
    """

    def __init__(self, path: str | os.PathLike[str], *, create: bool = True) -> None:
        self._path = Path(path)
        self._lock = threading.Lock()
        self._stamp: tuple[int, int, int] | None = None
        self._devices: dict[str, Device] = {}
        self._secret = b""
        if self._path.exists():
            self._load()
        elif create:
            self._modify(lambda devices: None)
        else:
            raise InvalidDataError(f"{self._path} does not exist")

    @property
    def path(self) -> Path:
        """The device file."""
        return self._path

    # -- reading ------------------------------------------------------------

    def _stat(self) -> tuple[int, int, int] | None:
        try:
            st = self._path.stat()
        except FileNotFoundError:
            return None
        return (st.st_mtime_ns, st.st_size, st.st_ino)

    def _parse(self, text: str) -> tuple[bytes, dict[str, Device]]:
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise InvalidDataError(f"{self._path} is not JSON: {exc}") from exc
        if not isinstance(data, dict) or data.get("v") != _VERSION:
            raise InvalidDataError(f"{self._path} is not a version-{_VERSION} device file")
        secret, entries = data.get("secret"), data.get("devices")
        if not isinstance(secret, str) or re.fullmatch(r"[0-9a-f]{64}", secret) is None:
            raise InvalidDataError(f"{self._path}: 'secret' must be 64 hex digits")
        if not isinstance(entries, dict):
            raise InvalidDataError(f"{self._path}: 'devices' must be an object")
        devices = {}
        for name, entry in entries.items():
            try:
                check_name(name)
                if not isinstance(entry, dict):
                    raise InvalidArgumentError("an entry must be an object")
                token_hash, epoch, created = (
                    entry.get(k) for k in ("token_hash", "epoch", "created")
                )
                if not (
                    isinstance(token_hash, str)
                    and re.fullmatch(r"[0-9a-f]{64}", token_hash)
                    and isinstance(epoch, str)
                    and re.fullmatch(r"[0-9a-f]{16}", epoch)
                    and isinstance(created, str)
                ):
                    raise InvalidArgumentError(
                        "token_hash, epoch (hex) and created must be strings"
                    )
                role = check_role(entry.get("role"))
                devices[name] = Device(name, role, token_hash, epoch, created)
            except InvalidArgumentError as exc:
                raise InvalidDataError(f"{self._path}: device {name!r}: {exc}") from exc
        return bytes.fromhex(secret), devices

    def _load(self) -> None:
        stamp = self._stat()
        if stamp is None:
            raise InvalidDataError(f"{self._path} has disappeared")
        self._secret, self._devices = self._parse(self._path.read_text(encoding="utf-8"))
        self._stamp = stamp

    def _fresh(self) -> None:
        if self._stat() != self._stamp:
            self._load()

    def devices(self) -> list[Device]:
        """Every device, by name."""
        with self._lock:
            self._fresh()
            return sorted(self._devices.values(), key=lambda device: device.name)

    def get(self, name: str) -> Device | None:
        """The device called ``name``, or None."""
        with self._lock:
            self._fresh()
            return self._devices.get(name)

    def secret(self) -> bytes:
        """The key that signs this console's session cookies."""
        with self._lock:
            self._fresh()
            return self._secret

    def authenticate(self, token: object) -> Device | None:
        """The device whose token this is, or None (compared in constant time)."""
        if not isinstance(token, str) or _TOKEN.fullmatch(token) is None:
            return None
        digest = _hash(token)
        found = None
        with self._lock:
            self._fresh()
            for device in self._devices.values():
                if hmac.compare_digest(device.token_hash, digest):
                    found = device
        return found

    # -- writing ------------------------------------------------------------

    def add(self, name: str, role: str, *, replace: bool = False) -> str:
        """Add a device (or give it a new token with ``replace``); returns its token, once.

        A new token ends the sessions of the old one.
        """
        check_name(name)
        checked = check_role(role)
        token = secrets.token_urlsafe(32)

        def change(devices: dict[str, Device]) -> None:
            if name in devices and not replace:
                raise InvalidArgumentError(
                    f"a device called {name!r} exists; pass replace to renew it"
                )
            devices[name] = Device(
                name=name,
                role=checked,
                token_hash=_hash(token),
                epoch=secrets.token_hex(8),
                created=datetime.now(UTC).isoformat(timespec="seconds"),
            )

        self._modify(change)
        return token

    def remove(self, name: str) -> None:
        """Remove a device: its token and sessions stop working at once."""

        def change(devices: dict[str, Device]) -> None:
            if name not in devices:
                raise InvalidArgumentError(f"no device is called {name!r}")
            del devices[name]

        self._modify(change)

    def _modify(self, change: Any) -> None:
        self._path.parent.mkdir(parents=True, exist_ok=True)
        lock_path = self._path.with_name(self._path.name + ".lock")
        with self._lock, open(lock_path, "a") as lock_file:
            fcntl.flock(lock_file, fcntl.LOCK_EX)
            if self._path.exists():
                secret, devices = self._parse(self._path.read_text(encoding="utf-8"))
            else:
                secret, devices = secrets.token_bytes(32), {}
            change(devices)
            document = {
                "v": _VERSION,
                "secret": secret.hex(),
                "devices": {
                    name: {
                        "role": device.role,
                        "token_hash": device.token_hash,
                        "epoch": device.epoch,
                        "created": device.created,
                    }
                    for name, device in sorted(devices.items())
                },
            }
            _write_atomically(self._path, json.dumps(document, indent=1) + "\n")
            self._secret, self._devices = secret, devices
            self._stamp = self._stat()


def _write_atomically(path: Path, text: str) -> None:
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8") as file:
            os.fchmod(file.fileno(), 0o600)
            file.write(text)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)
