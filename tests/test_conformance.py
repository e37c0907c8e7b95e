"""Every exported policy obeys the policy laws: speechbandit checked with its own kit.

The policies are found, not listed: every class in ``speechbandit.__all__``
that is a policy, built with each keyword set its ``_unit_test_params()``
classmethod yields (river's pattern), so a new policy cannot be left out.

Each (policy, law) is its own pytest item (``parametrize_with_laws``), so a failure names the
law and ``pytest -n`` spreads the laws over the workers. What the hand-written suite checked
before is now a law of ``check_policy``: select within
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
from speechbandit.policies import policy_kinds, policy_tags
from speechbandit.testing import POLICY_LAWS, PolicyLaw, parametrize_with_laws, yield_laws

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


#: Every (class, keyword set) with its parameters, labelled as the PARAMS are.
FACTORIES = {
    param.id: factory(*param.values)
    for param in PARAMS
    if param.values[1] is not None and param.id is not None
}


def test_the_policies_are_found() -> None:
    """Discovery finds the shipped policies (and not the protocols), every one registered."""
    classes = exported_policy_classes()
    names = {cls.__name__ for cls in classes}
    assert {"ThompsonSampling", "ColdStart", "UCB1", "KLUCB", "Uniform"} <= names
    assert not names & {"Policy", "PersistentPolicy", "BayesianPolicy"}
    assert all(policy_kinds()[cls.kind] is cls for cls in classes)  # type: ignore[attr-defined]


@pytest.mark.parametrize(("cls", "params"), PARAMS)
def test_every_policy_has_unit_test_params(cls: type, params: dict[str, Any] | None) -> None:
    """Each exported policy says how to build it (else the laws below would miss it)."""
    factory(cls, params)(seed=0)


@pytest.mark.slow
@parametrize_with_laws(FACTORIES)
def test_policy_obeys_the_law(law: PolicyLaw) -> None:
    """One item per (policy, law): it holds; the laws that hold for every kind are never skipped."""
    if law.law in UNIVERSAL_LAWS:
        assert law.skip_reason() is None, f"{law.subject} skipped {law.law}: {law.skip_reason()}"
    law()


@pytest.mark.parametrize(("cls", "params"), PARAMS)
def test_a_declared_update_rule_is_checked(cls: type, params: dict[str, Any] | None) -> None:
    """A policy declaring the Beta update (itself or what it wraps) gets an update law."""
    policy = factory(cls, params)(seed=0)
    while policy_tags(policy).wraps:
        policy = policy.policy
    if policy_tags(policy).beta_update:
        laws = yield_laws(factory(cls, params), laws=BAYESIAN_LAWS)
        assert any(law.skip_reason() is None for law in laws), (
            f"{cls.__name__} declares its update (PolicyTags.beta_update) but no update law applies"
        )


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
