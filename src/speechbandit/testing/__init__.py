"""A testing kit for code that plugs into speechbandit (the ``test`` extra).

Ship-tested laws for your own policy, reward source, synthesizer, responder or
robot driver, public Hypothesis strategies, and pytest fixtures (``pytest11``
plugin: ``sota_emulator``, ``ledger_path``, ``learner_factory``). speechbandit
checks every policy and adapter it ships with this kit. See docs/testing.md.

Examples
--------
>>> from speechbandit import SPEECH_ARMS, ThompsonSampling
>>> from speechbandit.testing import check_policy
>>> report = check_policy(lambda seed: ThompsonSampling(SPEECH_ARMS, seed=seed),
...                       laws=["conjugate update", "forgetting update"])
>>> [(r.law, r.outcome) for r in report.results]
[('conjugate update', 'passed'), ('forgetting update', 'skipped')]
"""

from __future__ import annotations

from .._extras import require

require("hypothesis", "test")

from . import strategies  # noqa: E402
from .adapters import (  # noqa: E402
    DRIVER_LAWS,
    RESPONDER_LAWS,
    REWARD_SOURCE_LAWS,
    SYNTHESIZER_LAWS,
    check_driver,
    check_responder,
    check_reward_source,
    check_synthesizer,
)
from .errors import ConformanceError  # noqa: E402
from .policy import POLICY_LAWS, check_policy  # noqa: E402
from .report import ConformanceReport, LawResult  # noqa: E402

__all__ = [
    "DRIVER_LAWS",
    "POLICY_LAWS",
    "RESPONDER_LAWS",
    "REWARD_SOURCE_LAWS",
    "SYNTHESIZER_LAWS",
    "ConformanceError",
    "ConformanceReport",
    "LawResult",
    "check_driver",
    "check_policy",
    "check_responder",
    "check_reward_source",
    "check_synthesizer",
    "strategies",
]
