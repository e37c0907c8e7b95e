"""Helpers of the console tests: a learner, devices, and logged-in HTTP clients."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import attrs
from starlette.testclient import TestClient

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.console import (
    AuditLog,
    Console,
    DeviceRegistry,
    Limits,
    audit_path,
    create_app,
    registry_path,
)

BASE = "http://127.0.0.1"
OBSERVERS = ("obs-a", "obs-b", "obs-c", "obs-d")


@attrs.define
class Setup:
    """A console over a fresh JSONL store, with one device of each kind."""

    path: Path
    learner: Learner
    registry: DeviceRegistry
    console: Console
    app: Any
    tokens: dict[str, str]

    def client(self, name: str | None = None, base_url: str = BASE) -> TestClient:
        """A client, logged in as ``name`` if given."""
        client = TestClient(self.app, base_url=base_url)
        if name is not None:
            response = client.post("/login", data={"token": self.tokens[name]})
            assert response.status_code == 200, response.text
        return client

    def decide(self) -> str:
        """The robot makes a decision (an encounter begins); its id."""
        with self.console.lock:
            return self.learner.decide().id

    def rewards(self) -> dict[str, dict[str, float]]:
        """Every decision's rewards, by signal."""
        with self.console.lock:
            return {
                did: {s: r.value for s, r in self.learner.decision(did).rewards.items()}
                for did in self.learner.decision_ids()
            }


def make_setup(
    folder: Path,
    *,
    limits: Limits | None = None,
    clock: Any = None,
    reward_timeout: float | None = None,
) -> Setup:
    """A console over ``folder/mall.jsonl`` with a tablet, four observers and an operator."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "mall.jsonl"
    learner = Learner.open(
        path,
        ThompsonSampling(SPEECH_ARMS, seed=11),
        learn_from="R_c",
        reward_timeout=reward_timeout,
        clock=clock,
    )
    registry = DeviceRegistry(registry_path(path))
    tokens = {
        "tablet": registry.add("tablet", "tablet"),
        "operator": registry.add("op", "operator"),
    }
    for name in OBSERVERS:
        tokens[name] = registry.add(name, "observer")
    console = Console(learner)
    app = create_app(
        console,
        registry,
        audit=AuditLog(audit_path(path)),
        limits=limits or Limits(request=(1e6, 1e6), post=(1e6, 1e6), login=(1e6, 1e6)),
    )
    return Setup(path, learner, registry, console, app, tokens)


def csrf_of(client: TestClient, page: str) -> str:
    """The CSRF token the page embeds."""
    match = re.search(r'name="csrf" content="([0-9a-f]+)"', client.get(page).text)
    assert match is not None
    return match.group(1)
