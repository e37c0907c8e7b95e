"""The field study's published numbers, shipped with the package.

The tables of "What you reward is what you learn" (HRI '26): per arm and
reward, the interactions ``n`` and successes under Thompson sampling (the
cold start and the whole run) and under uniform sampling, the share of
rounds each arm was chosen, and the significant GLM effects.

Examples
--------
>>> from speechbandit.paper import paper_counts, paper_chosen_rates
>>> paper_counts("R_u", "uniform")["FC"]
(76, 56)
>>> paper_counts("R_u", "thompson")["ND"]
(240, 146)
>>> paper_chosen_rates("R_u")["ND"]
0.5
"""

from __future__ import annotations

import copy
import functools
import json
from importlib import resources
from typing import Any, Final, Literal

from .errors import InvalidArgumentError

__all__ = [
    "REWARDS",
    "SOURCES",
    "paper_chosen_rates",
    "paper_counts",
    "paper_effects",
    "paper_tables",
]

Reward = Literal["R_u", "R_c", "R_t"]
Source = Literal["uniform", "thompson", "cold_start"]

#: The study's three rewards: user rating, conversation closure, >= 2 turns.
REWARDS: Final = ("R_u", "R_c", "R_t")
#: Where per-arm counts come from: the uniform-sampling run, the whole
#: Thompson-sampling run, or its cold start alone.
SOURCES: Final = ("uniform", "thompson", "cold_start")


@functools.cache
def _load() -> dict[str, Any]:
    text = resources.files("speechbandit").joinpath("data/paper_tables.json").read_text("utf-8")
    data: dict[str, Any] = json.loads(text)
    return data


def paper_tables() -> dict[str, Any]:
    """The whole transcription of the paper's tables, as a fresh dict (safe to modify).

    Examples
    --------
    >>> sorted(paper_tables()["rewards"])
    ['R_c', 'R_t', 'R_u']
    """
    return copy.deepcopy(_load())


def check_reward_name(reward: object) -> Reward:
    """``reward`` if it is one of :data:`REWARDS`, else :class:`InvalidArgumentError`."""
    if reward not in REWARDS:
        raise InvalidArgumentError(
            f"reward must be one of {', '.join(REWARDS)} (the paper's rewards), got {reward!r}"
        )
    return reward


def paper_counts(reward: str = "R_u", source: str = "uniform") -> dict[str, tuple[int, int]]:
    """Per arm name, ``(n, successes)`` of one of the paper's tables.

    Parameters
    ----------
    reward : {"R_u", "R_c", "R_t"}
        Which reward the successes count.
    source : {"uniform", "thompson", "cold_start"}
        The uniform-sampling run (Appendix Table A1; unbiased per-arm rates,
        mostly holidays), the whole Thompson-sampling run (Table 2; mostly
        weekdays), or its cold start.
    """
    check_reward_name(reward)
    if source not in SOURCES:
        raise InvalidArgumentError(f"source must be one of {', '.join(SOURCES)}, got {source!r}")
    data = _load()
    if source == "uniform":
        table = data["uniform"][reward]
    else:
        table = data["thompson"][reward]["all" if source == "thompson" else "cold_start"]
    return {name: (int(n), int(wins)) for name, (n, wins) in table.items()}


def paper_chosen_rates(reward: str = "R_u") -> dict[str, float]:
    """Per arm name, the share of the Thompson-sampling run it was chosen (Table 2), in [0, 1]."""
    check_reward_name(reward)
    rates = _load()["thompson"][reward]["chosen_rate_pct"]
    return {name: float(pct) / 100.0 for name, pct in rates.items()}


def paper_effects(reward: str = "R_u") -> dict[str, tuple[float, float]]:
    """The significant GLM terms (p < .05) for ``reward``: term -> (beta in log-odds, SE).

    Terms are written as in the paper: ``"ND:grp_single_T"``,
    ``"FC:motivation_education"``; baselines are arm SC, no crowd, a group,
    not asking directions, and function motivation.

    Examples
    --------
    >>> paper_effects("R_t")["ND:crowd_T"]
    (-1.73, 0.62)
    """
    check_reward_name(reward)
    terms = _load()["glm"]["significant"][reward]
    return {term: (float(beta), float(se)) for term, (beta, se) in terms.items()}
