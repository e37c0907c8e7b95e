"""Every exported policy obeys the policy laws: speechbandit checked with its own kit.

The policies are found, not listed: every class in ``speechbandit.__all__``
that is a policy, built with each keyword set its ``_unit_test_params()``
classmethod yields (river's pattern), so a new policy cannot be left out.

What the hand-written suite checked before is now a law of ``check_policy``: select within
the arms and ``allowed``, same seed same sequence, bad ``allowed``/context/reward/timestamp
and unknown arms refused without a change, update by name, add and remove arms, the dict
round trip, pickle and deepcopy, propensities summing to 1 and matching the selection
frequencies (tests/test_testing_kit.py proves each law fails a policy that breaks it).
The stored-form checks that are speechbandit's own (version, envelope) stay here.
"""

from __future__ import annotations

import copy
import inspect
import json
from collections.abc import Callable, Iterator
from typing import Any

import pytest

import speechbandit
from speechbandit import StateFormatError, policy_from_dict
from speechbandit.testing import POLICY_LAWS, check_policy

# Laws every shipped policy must pass, not skip (the others apply to some kinds only).
BAYESIAN_LAWS = ["conjugate update", "forgetting update", "half-life forgetting"]
UNIVERSAL_LAWS = [law for law in POLICY_LAWS if law not in BAYESIAN_LAWS]


def exported_policy_classes() -> list[type]:
    """The policy classes speechbandit exports: concrete classes with the Policy methods."""
    found = []
    for name in speechbandit.__all__:
        obj = getattr(speechbandit, name)
        if not inspect.isclass(obj) or getattr(obj, "_is_protocol", False):
            continue
        if all(callable(getattr(obj, m, None)) for m in ("select", "update", "propensities")):
            found.append(obj)
    return found


def _unit_test_params() -> Iterator[Any]:
    """One pytest param per (policy class, keyword set); a class without them fails."""
    for cls in exported_policy_classes():
        params = getattr(cls, "_unit_test_params", None)
        if params is None:
            yield pytest.param(cls, None, id=f"{cls.__name__}-missing-_unit_test_params")
            continue
        for i, kwargs in enumerate(params()):
            yield pytest.param(cls, kwargs, id=f"{cls.__name__}-{i}")


PARAMS = list(_unit_test_params())


def factory(cls: type, params: dict[str, Any] | None) -> Callable[..., Any]:
    """``factory(seed=n)``: ``cls(**params)`` with the seed replaced (and the rest copied)."""
    if params is None:
        pytest.fail(
            f"{cls.__name__} is exported from speechbandit but has no "
            "`_unit_test_params` classmethod: add `@classmethod def _unit_test_params(cls)` "
            "yielding keyword arguments that build it, so the conformance suite checks it"
        )

    def build(*, seed: int) -> Any:
        return cls(**{**copy.deepcopy(params), "seed": seed})

    return build


def test_the_policies_are_found() -> None:
    """Discovery finds the shipped policies (and not the protocols)."""
    names = {cls.__name__ for cls in exported_policy_classes()}
    assert {"ThompsonSampling", "ColdStart", "UCB1", "KLUCB", "Uniform"} <= names
    assert not names & {"Policy", "PersistentPolicy", "BayesianPolicy"}


@pytest.mark.slow
@pytest.mark.parametrize(("cls", "params"), PARAMS)
def test_policy_obeys_every_law(cls: type, params: dict[str, Any] | None) -> None:
    """check_policy passes; the laws that hold for every kind of policy ran rather than skipped."""
    report = check_policy(factory(cls, params))
    skipped = [r.law for r in report.results if r.outcome == "skipped" and r.law in UNIVERSAL_LAWS]
    assert not skipped, f"{cls.__name__} skipped {skipped}"
    if _declares_an_update(factory(cls, params)(seed=0)):
        ran = {r.law for r in report.results if r.outcome == "passed"}
        assert ran & set(BAYESIAN_LAWS), (
            f"{cls.__name__} declares its update (forgetting) but no update law ran"
        )


def _declares_an_update(policy: Any) -> bool:
    """Whether the policy (or the one it wraps) states its Beta update rule in config()."""
    while isinstance(getattr(policy, "policy", None), speechbandit.Policy):
        policy = policy.policy
    return hasattr(policy, "posteriors") and "forgetting" in policy.config()


@pytest.mark.parametrize(("cls", "params"), PARAMS)
def test_policy_from_dict_reads_every_policy(cls: type, params: dict[str, Any] | None) -> None:
    """The generic reader rebuilds every exported policy from its stored form, exactly."""
    policy = factory(cls, params)(seed=5)
    stored = json.loads(json.dumps(policy.to_dict()))
    assert stored["version"] == 1
    assert policy_from_dict(stored).to_dict() == policy.to_dict()


@pytest.mark.parametrize(("cls", "params"), PARAMS)
def test_malformed_dict_is_a_clear_error(cls: type, params: dict[str, Any] | None) -> None:
    """A stored policy of another version, class or shape raises StateFormatError."""
    policy = factory(cls, params)(seed=0)
    good = policy.to_dict()
    variants = [
        {**good, "version": 99},
        {**good, "format": "pickle"},
        {**good, "policy": "Nope"},
        {**good, "state": None},
        {**good, "config": {**good["config"], "arms": "SC"}},
        {**good, "state": {**good["state"], "rng": {"bit_generator": "Nope"}}},
        [],
    ]
    for bad in variants:
        with pytest.raises(StateFormatError):
            cls.from_dict(bad)  # type: ignore[attr-defined]
        with pytest.raises(StateFormatError):
            policy_from_dict(bad)
