"""pytest fixtures for projects that plug into speechbandit (the ``pytest11`` entry point).

Installed with speechbandit, so a downstream test suite gets them without an
import:

``sota_emulator``
    A :class:`~speechbandit.adapters.sota.SotaEmulator` serving on a real
    pseudo-terminal (``sota_emulator.port`` is the device to open).
``ledger_path``
    A fresh SQLite store path in the test's temporary folder.
``learner_factory``
    ``learner_factory(policy=None, *, path=None, **options)`` opens a
    :class:`~speechbandit.Learner` (by default on ``ledger_path``, with a
    seeded ``ThompsonSampling`` over the six speech arms) and closes every
    learner it opened when the test ends.
``stub_server``
    ``stub_server(respond)`` starts a loopback JSON HTTP server
    (:class:`~speechbandit.testing.http.StubServer`), closed when the test ends.

Only pytest is imported here, so loading the plugin costs nothing until a
fixture is used.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

__all__ = ["learner_factory", "ledger_path", "sota_emulator", "stub_server"]


@pytest.fixture
def sota_emulator() -> Iterator[Any]:
    """The Sota emulator on a pseudo-terminal, closed after the test."""
    from speechbandit.adapters.sota import SotaEmulator

    with SotaEmulator.on_pty(seed=0) as emulator:
        yield emulator


@pytest.fixture
def ledger_path(tmp_path: Path) -> Path:
    """Where a test's ledger lives: ``<tmp_path>/ledger.db`` (not created yet)."""
    return tmp_path / "ledger.db"


@pytest.fixture
def learner_factory(ledger_path: Path) -> Iterator[Callable[..., Any]]:
    """Opens learners on ``ledger_path`` (or ``path=``) and closes them after the test."""
    from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling

    opened: list[Any] = []

    def open_learner(policy: Any = None, *, path: Any = None, **options: Any) -> Any:
        where = ledger_path if path is None else Path(path)
        if policy is None and not where.exists() and not options.get("readonly"):
            policy = ThompsonSampling(SPEECH_ARMS, seed=0)
        learner = Learner.open(where, policy, **options)
        opened.append(learner)
        return learner

    yield open_learner
    for learner in reversed(opened):
        learner.close()


@pytest.fixture
def stub_server() -> Iterator[Callable[..., Any]]:
    """``stub_server(respond)``: a loopback JSON server answering with ``respond(request)``."""
    from .http import StubServer

    started: list[StubServer] = []

    def start(respond: Callable[..., Any] | None = None) -> StubServer:
        server = StubServer(respond)
        started.append(server)
        return server

    yield start
    for server in started:
        server.close()
