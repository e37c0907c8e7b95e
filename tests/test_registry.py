"""The policy registry: a user's own kind is stored, reopened, simulated and configured."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any, ClassVar

import pytest

import speechbandit
from speechbandit import (
    SPEECH_ARMS,
    ColdStart,
    InvalidArgumentError,
    Learner,
    PolicyTags,
    StateFormatError,
    ThompsonSampling,
    Uniform,
    policy_from_dict,
    policy_kinds,
    register_policy,
)
from speechbandit.policies import LEGACY_KINDS, policy_tags


class MyTS(ThompsonSampling):
    """A user's Thompson sampler under a kind of its own."""

    kind = "registry-test-ts"


class Plain:
    """A policy that subclasses nothing: registered by hand."""

    kind: ClassVar[str] = "registry-test-plain"


def test_a_subclass_with_its_own_kind_registers_itself() -> None:
    """Defining the class is enough: policy_kinds() has it, with its base's tags."""
    assert policy_kinds()["registry-test-ts"] is MyTS
    assert policy_tags(MyTS) == policy_tags(ThompsonSampling)
    assert policy_tags(ThompsonSampling).beta_update and not policy_tags(Uniform).bayesian


def test_a_subclass_without_a_kind_is_not_registered() -> None:
    """A subclass that keeps its base's kind is not a second entry (nor an error)."""

    class Tweaked(ThompsonSampling):
        pass

    assert policy_kinds()["thompson"] is ThompsonSampling


def test_the_shipped_kinds_and_the_fleet_are_registered() -> None:
    """Every kind of the conventions page, and the fleet's (which registers itself)."""
    kinds = policy_kinds()
    for kind in ("thompson", "ucb1", "klucb", "uniform", "cold-start", "logistic-thompson"):
        assert kinds[kind].kind == kind
    assert {"stratified-thompson", "linucb", "fleet"} <= set(kinds)
    assert dict(LEGACY_KINDS) == {
        "ThompsonSampling": "thompson",
        "ColdStart": "cold-start",
        "UCB1": "ucb1",
        "KLUCB": "klucb",
        "Uniform": "uniform",
    }


def test_a_users_policy_reopens_as_itself(tmp_path: Path) -> None:
    """Learner.open, decide, reward, close, reopen: the store gives back a MyTS, exactly."""
    path = tmp_path / "mine.db"
    with Learner.open(path, policy=MyTS(SPEECH_ARMS, forgetting=0.9, seed=3)) as learner:
        for _ in range(5):
            decision = learner.decide()
            learner.reward(decision.id, 1.0)
        stored = learner.policy.to_dict()
    with Learner.open(path) as again:
        assert type(again.policy) is MyTS
        assert again.policy.to_dict() == stored
    assert type(policy_from_dict(stored)) is MyTS
    # Opening with the same policy resumes (no mismatch), and its subclass's kind is kept.
    with Learner.open(path, policy=MyTS(SPEECH_ARMS, forgetting=0.9, seed=3)) as resumed:
        assert resumed.policy.name == "registry-test-ts"


def test_an_explicit_registration_and_its_errors() -> None:
    """register_policy takes a class with a kebab-case kind; a kind taken by another is refused."""
    assert register_policy(Plain) is Plain
    assert register_policy(Plain) is Plain  # the same class again is harmless
    assert policy_kinds()["registry-test-plain"] is Plain

    class Impostor:
        kind = "thompson"

    with pytest.raises(InvalidArgumentError, match="'thompson' is already registered by"):
        register_policy(Impostor)
    assert policy_kinds()["thompson"] is ThompsonSampling

    class CamelCase:
        kind = "MyPolicy"

    with pytest.raises(InvalidArgumentError, match="kebab-case"):
        register_policy(CamelCase)
    with pytest.raises(InvalidArgumentError, match="takes a class"):
        register_policy("thompson")  # type: ignore[type-var]
    with pytest.raises(InvalidArgumentError, match="already registered"):

        class Clash(ThompsonSampling):
            kind = "ucb1"


def test_an_unknown_stored_kind_says_what_to_do() -> None:
    """A store of a kind nobody registered: StateFormatError naming the kind and the fix."""
    stored = {**ThompsonSampling(SPEECH_ARMS, seed=0).to_dict(), "policy": "nobody-made-me"}
    with pytest.raises(StateFormatError, match="'nobody-made-me'.*register_policy"):
        policy_from_dict(stored)
    with pytest.raises(StateFormatError, match="unknown stored policy 'registry-test-plain'"):
        policy_from_dict({**stored, "policy": "registry-test-plain"})  # no from_dict


def test_malformed_tags_are_refused() -> None:
    """__policy_tags__ must be a PolicyTags."""

    class Odd:
        __policy_tags__ = {"contextual": True}

    with pytest.raises(InvalidArgumentError, match="must be a PolicyTags"):
        policy_tags(Odd)
    assert policy_tags(object()) == PolicyTags(stored_form=False)


def test_the_core_does_not_import_the_fleet() -> None:
    """The policies -> fleet import loop is gone: the fleet registers itself when imported."""
    code = (
        "import sys, speechbandit.policies as p, speechbandit.ledger\n"
        "assert 'speechbandit.fleet' not in sys.modules, 'the core imported the fleet'\n"
        "assert 'fleet' in p.policy_kinds()\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_simulate_runs_every_registered_kind() -> None:
    """A kind without a vectorized twin runs its own policy; wrappers are refused by name."""
    from speechbandit.sim import paper_environment, simulate

    result = simulate(
        "registry-test-ts", paper_environment("R_u"), rounds=20, replications=4, seed=1
    )
    assert result.policy == "registry-test-ts" and result.chosen.shape == (4, 50)
    with pytest.raises(InvalidArgumentError, match="'cold-start' wraps another policy"):
        simulate("cold-start", paper_environment("R_u"))


@pytest.mark.slow
def test_sweep_takes_every_kind_simulate_runs() -> None:
    """The sweep's policy axis is the registry's: logistic-thompson and a user's kind too."""
    from speechbandit.sim import sweep

    grid = sweep(
        policy=["registry-test-ts", "logistic-thompson"],
        environment="paper-contextual",
        forgetting=[1.0, 0.9],
        rounds=10,
        pulls_per_arm=1,
        replications=4,
        scheduler="serial",
    )
    assert {(d.policy, d.forgetting) for d in grid.designs} == {
        ("registry-test-ts", 1.0),
        ("registry-test-ts", 0.9),
        ("logistic-thompson", 1.0),
        ("logistic-thompson", 0.9),
    }
    with pytest.raises(InvalidArgumentError, match="needs an environment with contexts"):
        sweep(policy="logistic-thompson", environment="paper", scheduler="serial")


def test_robot_toml_builds_a_registered_kind(tmp_path: Path) -> None:
    """[policy] kind names any registered kind; a Bayesian one runs behind the cold start."""
    from speechbandit.robot.config import parse_config

    data: dict[str, Any] = {
        "store": {"path": "a.db"},
        "policy": {"kind": "registry-test-ts", "forgetting": 0.8, "pulls_per_arm": 2, "seed": 1},
    }
    policy = parse_config(data, base=tmp_path).policy()
    assert isinstance(policy, ColdStart) and type(policy.policy) is MyTS
    assert policy.policy.forgetting == 0.8
    uniform = parse_config({**data, "policy": {"kind": "uniform"}}, base=tmp_path).policy()
    assert type(uniform) is Uniform
    with pytest.raises(speechbandit.robot.config.ConfigError, match="registry-test-ts"):
        parse_config({**data, "policy": {"kind": "nope"}}, base=tmp_path)


def test_policy_factory_means_one_call_shape() -> None:
    """The kit's and contextual OPE's factories have names of their own; the old ones warn."""
    import speechbandit.analysis.contextual_ope as ope
    import speechbandit.testing.policy as kit
    from speechbandit.sim import PolicyFactory

    assert PolicyFactory is speechbandit.sim.runner.PolicyFactory
    with pytest.warns(DeprecationWarning, match="renamed SeededFactory"):
        assert kit.PolicyFactory is kit.SeededFactory
    with pytest.warns(DeprecationWarning, match="renamed FreshPolicy"):
        assert ope.PolicyFactory is ope.FreshPolicy
    with pytest.raises(AttributeError):
        kit.NoSuchName  # noqa: B018
