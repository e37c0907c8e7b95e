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
from .errors import SchedulerError
from .results import SimulationResult, plot_arm_share, plot_cumulative_reward
from .runner import MAX_CHUNK_BYTES, MAX_DECISIONS, POLICY_NAMES, PolicyFactory, simulate
from .sweeps import (
    SWEEP_COLUMNS,
    SWEEP_ENVIRONMENTS,
    Design,
    SweepResult,
    load_sweep,
    sweep,
    sweep_environment,
)

__all__ = [
    "CONTEXTUAL_POLICY_NAMES",
    "DEFAULT_CONTEXT_MIX",
    "MAX_CHUNK_BYTES",
    "MAX_DECISIONS",
    "POLICY_NAMES",
    "SWEEP_COLUMNS",
    "SWEEP_ENVIRONMENTS",
    "BernoulliEnvironment",
    "ContextualSimulationResult",
    "ContextualEnvironment",
    "Design",
    "DriftingEnvironment",
    "Environment",
    "PolicyFactory",
    "SchedulerError",
    "SimulationResult",
    "SweepResult",
    "paper_contextual_environment",
    "paper_environment",
    "load_sweep",
    "plot_arm_share",
    "plot_cumulative_reward",
    "simulate",
    "spec_from_environment",
    "sweep",
    "sweep_environment",
]
