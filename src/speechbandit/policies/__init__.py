"""Bandit policies, one module each, and the reader of their stored form."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..errors import StateFormatError
from .cold_start import ColdStart
from .klucb import KLUCB
from .thompson import ThompsonSampling
from .ucb1 import UCB1
from .uniform import Uniform

__all__ = ["KLUCB", "UCB1", "ColdStart", "ThompsonSampling", "Uniform", "policy_from_dict"]

_CLASSES: dict[str, Any] = {
    cls.name: cls for cls in (ThompsonSampling, ColdStart, UCB1, KLUCB, Uniform)
}


def policy_from_dict(data: object) -> Any:
    """Rebuild any speechbandit policy from its ``to_dict()`` output.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, UCB1, policy_from_dict
    >>> policy_from_dict(UCB1(SPEECH_ARMS).to_dict())
    UCB1(arms=[SC, SD, NC, ND, FC, FD])
    """
    if not isinstance(data, Mapping):
        raise StateFormatError(f"a stored policy must be a mapping, got {type(data).__name__}")
    if data.get("policy") == "fleet":
        from ..fleet.policy import FleetPolicy

        return FleetPolicy.from_dict(data)
    cls = _CLASSES.get(str(data.get("policy")))
    if cls is None:
        raise StateFormatError(
            f"unknown stored policy {data.get('policy')!r}; known: {', '.join(sorted(_CLASSES))}"
        )
    return cls.from_dict(data)
