"""speechbandit: a robot learns how to speak, online, from rewards.

Thompson sampling (and UCB and uniform baselines) over speech styles
(speaking rate x verbosity), as in the field study "What you reward is what
you learn" (HRI '26).

``import speechbandit`` is cheap: each public name is imported from its module
the first time it is used (PEP 562), so a script that needs only the ledger
never pays for the analysis, and ``speechbandit --help`` starts at once.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the same names, for type checkers and the API reference
    from .arms import (
        RATES,
        SPEECH_ARMS,
        VERBOSITIES,
        Arm,
        NamedArm,
        SpeechArm,
        arm_from_dict,
        arm_grid,
        arm_to_dict,
        find_arm,
    )
    from .beta import Beta
    from .context import PAPER_CONTEXT, AskDirectionDetector, ContextSource, ContextSpec
    from .errors import (
        AdapterError,
        ClosedError,
        ContextError,
        InvalidArgumentError,
        InvalidRewardError,
        MissingExtraError,
        SpeechBanditError,
        StateFormatError,
        UnknownArmError,
    )
    from .ledger import Decision, Learner
    from .policies import (
        KLUCB,
        UCB1,
        ColdStart,
        ConstrainedThompson,
        LinUCB,
        LogisticThompson,
        PolicyTags,
        StratifiedThompson,
        ThompsonSampling,
        Uniform,
        policy_from_dict,
        policy_kinds,
        register_policy,
    )
    from .propensity import thompson_propensities
    from .protocols import (
        NO_REWARD,
        BayesianPolicy,
        Context,
        NoReward,
        PersistentPolicy,
        Policy,
        RewardSource,
    )
    from .robot import Encounter, Robot

__version__ = "0.1.0"

#: Every public name, and the module (under speechbandit) it comes from; sorted like
#: ``__all__`` (case-insensitively). tests/test_exported_members.py checks the three lists agree.
_EXPORTS: dict[str, str] = {
    "AdapterError": "errors",
    "Arm": "arms",
    "arm_from_dict": "arms",
    "arm_grid": "arms",
    "arm_to_dict": "arms",
    "AskDirectionDetector": "context",
    "BayesianPolicy": "protocols",
    "Beta": "beta",
    "ClosedError": "errors",
    "ColdStart": "policies",
    "ConstrainedThompson": "policies",
    "Context": "protocols",
    "ContextError": "errors",
    "ContextSource": "context",
    "ContextSpec": "context",
    "Decision": "ledger",
    "Encounter": "robot",
    "find_arm": "arms",
    "InvalidArgumentError": "errors",
    "InvalidRewardError": "errors",
    "KLUCB": "policies",
    "Learner": "ledger",
    "LinUCB": "policies",
    "LogisticThompson": "policies",
    "MissingExtraError": "errors",
    "NamedArm": "arms",
    "NO_REWARD": "protocols",
    "NoReward": "protocols",
    "PAPER_CONTEXT": "context",
    "PersistentPolicy": "protocols",
    "Policy": "protocols",
    "policy_from_dict": "policies",
    "policy_kinds": "policies",
    "PolicyTags": "policies",
    "RATES": "arms",
    "register_policy": "policies",
    "RewardSource": "protocols",
    "Robot": "robot",
    "SPEECH_ARMS": "arms",
    "SpeechArm": "arms",
    "SpeechBanditError": "errors",
    "StateFormatError": "errors",
    "StratifiedThompson": "policies",
    "thompson_propensities": "propensity",
    "ThompsonSampling": "policies",
    "UCB1": "policies",
    "Uniform": "policies",
    "UnknownArmError": "errors",
    "VERBOSITIES": "arms",
}

__all__ = [
    "__version__",
    "AdapterError",
    "Arm",
    "arm_from_dict",
    "arm_grid",
    "arm_to_dict",
    "AskDirectionDetector",
    "BayesianPolicy",
    "Beta",
    "ClosedError",
    "ColdStart",
    "ConstrainedThompson",
    "Context",
    "ContextError",
    "ContextSource",
    "ContextSpec",
    "Decision",
    "Encounter",
    "find_arm",
    "InvalidArgumentError",
    "InvalidRewardError",
    "KLUCB",
    "Learner",
    "LinUCB",
    "LogisticThompson",
    "MissingExtraError",
    "NamedArm",
    "NO_REWARD",
    "NoReward",
    "PAPER_CONTEXT",
    "PersistentPolicy",
    "Policy",
    "policy_from_dict",
    "policy_kinds",
    "PolicyTags",
    "RATES",
    "register_policy",
    "RewardSource",
    "Robot",
    "SPEECH_ARMS",
    "SpeechArm",
    "SpeechBanditError",
    "StateFormatError",
    "StratifiedThompson",
    "thompson_propensities",
    "ThompsonSampling",
    "UCB1",
    "Uniform",
    "UnknownArmError",
    "VERBOSITIES",
]


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use (PEP 562)."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'speechbandit' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
