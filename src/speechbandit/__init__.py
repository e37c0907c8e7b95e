"""speechbandit: a robot learns how to speak, online, from rewards.

Thompson sampling (and UCB and uniform baselines) over speech styles
(speaking rate x verbosity), as in the field study "What you reward is what
you learn" (HRI '26).
"""

from __future__ import annotations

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
    LinUCB,
    LogisticThompson,
    StratifiedThompson,
    ThompsonSampling,
    Uniform,
    policy_from_dict,
)
from .propensity import thompson_propensities
from .protocols import NO_REWARD, Context, NoReward, PersistentPolicy, Policy, RewardSource
from .robot import Encounter, Robot

__version__ = "0.1.0"

__all__ = [
    "KLUCB",
    "AdapterError",
    "AskDirectionDetector",
    "MissingExtraError",
    "NO_REWARD",
    "PAPER_CONTEXT",
    "RATES",
    "SPEECH_ARMS",
    "UCB1",
    "VERBOSITIES",
    "Arm",
    "Beta",
    "ColdStart",
    "Context",
    "ContextSource",
    "ContextSpec",
    "Decision",
    "Encounter",
    "InvalidArgumentError",
    "InvalidRewardError",
    "Learner",
    "LinUCB",
    "LogisticThompson",
    "NamedArm",
    "NoReward",
    "PersistentPolicy",
    "Policy",
    "RewardSource",
    "Robot",
    "SpeechArm",
    "SpeechBanditError",
    "StateFormatError",
    "StratifiedThompson",
    "ThompsonSampling",
    "Uniform",
    "UnknownArmError",
    "__version__",
    "arm_from_dict",
    "arm_grid",
    "arm_to_dict",
    "find_arm",
    "policy_from_dict",
    "thompson_propensities",
]
