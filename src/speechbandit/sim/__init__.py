"""Simulation: run the field study, or any design, thousands of times in seconds.

Examples
--------
>>> from speechbandit.sim import paper_environment, simulate
>>> result = simulate("thompson", paper_environment("R_u"), replications=100, seed=3)
>>> result.total_rounds, result.best_arm
(480, 'FC')
"""

from __future__ import annotations

from .contextual import CONTEXTUAL_POLICY_NAMES, ContextualSimulationResult, spec_from_environment
from .environments import (
    DEFAULT_CONTEXT_MIX,
    BernoulliEnvironment,
    ContextualEnvironment,
    DriftingEnvironment,
    Environment,
    paper_contextual_environment,
    paper_environment,
)
from .results import SimulationResult, plot_arm_share, plot_cumulative_reward
from .runner import POLICY_NAMES, PolicyFactory, simulate

__all__ = [
    "CONTEXTUAL_POLICY_NAMES",
    "DEFAULT_CONTEXT_MIX",
    "POLICY_NAMES",
    "BernoulliEnvironment",
    "ContextualSimulationResult",
    "ContextualEnvironment",
    "DriftingEnvironment",
    "Environment",
    "PolicyFactory",
    "SimulationResult",
    "paper_contextual_environment",
    "paper_environment",
    "plot_arm_share",
    "plot_cumulative_reward",
    "simulate",
    "spec_from_environment",
]
