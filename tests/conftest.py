"""Shared fixtures and settings."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from .fleet_helpers import RedisServer, redis_binary_or_skip

# Derandomised in CI, so a run is repeatable; locally Hypothesis explores.
settings.register_profile(
    "ci", derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("dev", deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else "dev")

# The testing kit's fixtures (sota_emulator, ledger_path, learner_factory, stub_server).
# Installed, speechbandit registers them as a pytest11 plugin; imported here too, so the
# suite has them when it runs from a source tree whose install predates the entry point.
from speechbandit.testing.plugin import (  # noqa: E402, F401
    learner_factory,
    ledger_path,
    sota_emulator,
    stub_server,
)


@pytest.fixture
def redis_server(tmp_path: Path) -> Iterator[RedisServer]:
    """A fresh redis-server on a free loopback port (appendfsync always), for one test."""
    redis_binary_or_skip()
    server = RedisServer(tmp_path / "redis")
    server.folder.mkdir()
    server.start()
    try:
        yield server
    finally:
        server.kill()
