"""Shared fixtures and settings."""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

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
