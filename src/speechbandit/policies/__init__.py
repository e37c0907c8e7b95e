"""Bandit policies, one module each, the registry of their kinds and the reader of their
stored form."""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any, Final

from ..errors import StateFormatError
from ._registry import (
    PolicyTags,
    find_kind,
    legacy_kinds,
    policy_kinds,
    policy_tags,
    register_policy,
)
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
    "PolicyTags",
    "StratifiedThompson",
    "ThompsonSampling",
    "Uniform",
    "policy_from_dict",
    "policy_kinds",
    "policy_tags",
    "register_policy",
]

#: The stored names of stores written before policy kinds were kebab-case (the
#: class names), and the kind each is read as (each class's ``stored_aliases``).
LEGACY_KINDS: Final[Mapping[str, str]] = MappingProxyType(legacy_kinds())


def policy_from_dict(data: object) -> Any:
    """Rebuild any registered policy from its ``to_dict()`` output.

    The stored ``"policy"`` names the kind; its class (from
    :func:`~speechbandit.policy_kinds`, your own registered ones included)
    reads the rest.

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
    stored = data.get("policy")
    cls = find_kind(stored) if isinstance(stored, str) else None
    from_dict = getattr(cls, "from_dict", None)
    if not callable(from_dict):
        raise StateFormatError(
            f"unknown stored policy {stored!r}; known: {', '.join(policy_kinds())} "
            "(a policy class of your own must be imported, or registered with "
            "speechbandit.register_policy, before its store is opened)"
        )
    return from_dict(data)
