"""A testing kit for code that plugs into speechbandit (the ``test`` extra).

Ship-tested laws for your own policy, reward source, synthesizer, responder or
robot driver, public Hypothesis strategies, and pytest fixtures (``pytest11``
plugin: ``sota_emulator``, ``ledger_path``, ``learner_factory``, ``stub_server``).
speechbandit checks every policy and adapter it ships with this kit. See
docs/testing.md.

The names are imported on first use, so the pytest plugin (loaded by every
pytest run where speechbandit is installed) costs nothing, and a missing
Hypothesis is a :class:`~speechbandit.MissingExtraError` naming the ``test``
extra only when the kit is used.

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

import importlib
from typing import TYPE_CHECKING, Any

from .._extras import require

if TYPE_CHECKING:
    from . import strategies
    from .adapters import (
        DRIVER_LAWS,
        RESPONDER_LAWS,
        REWARD_SOURCE_LAWS,
        SYNTHESIZER_LAWS,
        check_driver,
        check_responder,
        check_reward_source,
        check_synthesizer,
    )
    from .errors import ConformanceError
    from .policy import (
        POLICY_LAWS,
        PolicyLaw,
        PolicyTags,
        SeededFactory,
        check_policy,
        parametrize_with_laws,
        policy_tags,
        yield_laws,
    )
    from .report import ConformanceReport, LawResult
    from .seams import (
        CONTEXT_SOURCE_LAWS,
        LISTENER_LAWS,
        VOICE_LAWS,
        check_context_source,
        check_listener,
        check_voice,
    )

#: Every public name, and the module (under speechbandit.testing) it comes from.
_EXPORTS: dict[str, str] = {
    "CONTEXT_SOURCE_LAWS": "seams",
    "ConformanceError": "errors",
    "ConformanceReport": "report",
    "DRIVER_LAWS": "adapters",
    "LawResult": "report",
    "LISTENER_LAWS": "seams",
    "POLICY_LAWS": "policy",
    "PolicyLaw": "policy",
    "PolicyTags": "policy",
    "SeededFactory": "policy",
    "RESPONDER_LAWS": "adapters",
    "REWARD_SOURCE_LAWS": "adapters",
    "SYNTHESIZER_LAWS": "adapters",
    "VOICE_LAWS": "seams",
    "check_context_source": "seams",
    "check_driver": "adapters",
    "check_listener": "seams",
    "check_policy": "policy",
    "check_responder": "adapters",
    "check_reward_source": "adapters",
    "check_synthesizer": "adapters",
    "check_voice": "seams",
    "parametrize_with_laws": "policy",
    "policy_tags": "policy",
    "yield_laws": "policy",
}

__all__ = [
    "CONTEXT_SOURCE_LAWS",
    "DRIVER_LAWS",
    "LISTENER_LAWS",
    "POLICY_LAWS",
    "RESPONDER_LAWS",
    "REWARD_SOURCE_LAWS",
    "SYNTHESIZER_LAWS",
    "VOICE_LAWS",
    "ConformanceError",
    "ConformanceReport",
    "LawResult",
    "PolicyLaw",
    "PolicyTags",
    "SeededFactory",
    "check_context_source",
    "check_driver",
    "check_listener",
    "check_policy",
    "check_responder",
    "check_reward_source",
    "check_synthesizer",
    "check_voice",
    "parametrize_with_laws",
    "policy_tags",
    "strategies",
    "yield_laws",
]


def __getattr__(name: str) -> Any:
    """Import a name of the kit on first use; Hypothesis must be installed (extra ``test``)."""
    if name == "strategies":
        require("hypothesis", "test")
        value: Any = importlib.import_module(".strategies", __name__)
    elif name in _EXPORTS:
        require("hypothesis", "test")
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    else:
        raise AttributeError(f"module 'speechbandit.testing' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
