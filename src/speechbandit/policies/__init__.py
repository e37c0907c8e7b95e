"""Bandit policies, one module each, and the reader of their stored form."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

from ..errors import StateFormatError
from .cold_start import ColdStart
from .constrained_thompson import ConstrainedThompson
from .klucb import KLUCB
from .linucb import LinUCB
from .logistic_thompson import LogisticThompson
from .stratified_thompson import StratifiedThompson
from .thompson import ThompsonSampling
from .ucb1 import UCB1
from .uniform import Uniform

__all__ = [
    "KLUCB",
    "LEGACY_KINDS",
    "UCB1",
    "ColdStart",
    "ConstrainedThompson",
    "LinUCB",
    "LogisticThompson",
    "StratifiedThompson",
    "ThompsonSampling",
    "Uniform",
    "policy_from_dict",
]

_CLASSES: dict[str, Any] = {
    cls.kind: cls for cls in (ThompsonSampling, ColdStart, UCB1, KLUCB, Uniform)
}
#: The stored names of stores written before policy kinds were kebab-case (the
#: class names), and the kind each is read as.
LEGACY_KINDS: Final[Mapping[str, str]] = {cls.__name__: kind for kind, cls in _CLASSES.items()}
_CLASSES.update(
    {cls.kind: cls for cls in (LogisticThompson, StratifiedThompson, LinUCB, ConstrainedThompson)}
)


def policy_from_dict(data: object) -> Any:
    """Rebuild any speechbandit policy from its ``to_dict()`` output.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, UCB1, policy_from_dict
    >>> stored = UCB1(SPEECH_ARMS).to_dict()
    >>> stored["policy"]
    'ucb1'
    >>> policy_from_dict(stored)
    UCB1(arms=[SC, SD, NC, ND, FC, FD])

    Stores written with the old class names (``"UCB1"``) are read too.
    """
    if not isinstance(data, Mapping):
        raise StateFormatError(f"a stored policy must be a mapping, got {type(data).__name__}")
    if data.get("policy") == "fleet":
        from ..fleet.policy import FleetPolicy

        return FleetPolicy.from_dict(data)
    stored = data.get("policy")
    kind = LEGACY_KINDS.get(stored, stored) if isinstance(stored, str) else None
    cls = _CLASSES.get(kind) if kind is not None else None
    if cls is None:
        raise StateFormatError(
            f"unknown stored policy {data.get('policy')!r}; known: {', '.join(sorted(_CLASSES))}"
        )
    return cls.from_dict(data)
