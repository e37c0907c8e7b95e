"""The reward console: the visitors' rating tablet, the observers' votes, the operator's status.

A small Starlette app around a :class:`~speechbandit.Learner` and the lock
that serialises calls on it. Every device and observer logs in with its own
token; a rating or a decisive vote reaches the learner at once. See
``docs/console.md``.

Examples
--------
>>> import tempfile, pathlib
>>> from starlette.testclient import TestClient
>>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> learner = Learner.open(folder / "mall.jsonl", ThompsonSampling(SPEECH_ARMS, seed=4))
>>> registry = DeviceRegistry(registry_path(folder / "mall.jsonl"))
>>> token = registry.add("entrance", "tablet")
>>> console = Console(learner)
>>> client = TestClient(create_app(console, registry), base_url="http://127.0.0.1")
>>> client.get("/api/encounter").status_code   # no session: refused
401
>>> client.post("/login", data={"token": token}).url.path
'/tablet'
>>> decision = learner.decide()
>>> client.get("/api/encounter").json()["open"]
True
>>> learner.close()
"""

from __future__ import annotations

from .app import Limits, create_app
from .audit import AuditLog, audit_path
from .console import Console
from .context import OPERATOR_VARIABLES, OperatorContext
from .devices import ROLES, Device, DeviceRegistry, Role, registry_path
from .errors import DeviceError, DeviceFileError, Refused
from .feed import EncounterFeed, LatestDecision
from .ratelimit import RateLimiter, TokenBucket
from .server import ServerHandle, ServerLimits, serve, serve_in_thread
from .sessions import SESSION_COOKIE, SessionSigner, SessionTable

__all__ = [
    "OPERATOR_VARIABLES",
    "ROLES",
    "SESSION_COOKIE",
    "AuditLog",
    "Console",
    "Device",
    "DeviceError",
    "DeviceFileError",
    "DeviceRegistry",
    "EncounterFeed",
    "LatestDecision",
    "Limits",
    "OperatorContext",
    "RateLimiter",
    "Refused",
    "Role",
    "ServerHandle",
    "ServerLimits",
    "SessionSigner",
    "SessionTable",
    "TokenBucket",
    "audit_path",
    "create_app",
    "registry_path",
    "serve",
    "serve_in_thread",
]
