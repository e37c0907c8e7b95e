"""Interleaved select, update, add/remove arm and store/restore, against a model."""

from __future__ import annotations

import copy
import json
import math

from hypothesis import settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from speechbandit import ColdStart, NamedArm, ThompsonSampling, policy_from_dict

from .strategies import rewards


class PolicyMachine(RuleBasedStateMachine):
    """A cold-started Thompson sampler must track a plain dict of Beta counts."""

    def __init__(self) -> None:
        super().__init__()
        self.names = ["a", "b", "c"]
        self.model = {name: [1.0, 1.0] for name in self.names}
        self.policy = ColdStart(
            ThompsonSampling([NamedArm(n) for n in self.names], seed=1), pulls_per_arm=1, seed=2
        )
        self.fresh = 3

    @rule(data=st.data())
    def select(self, data: st.DataObject) -> None:
        allowed = data.draw(st.none() | st.sets(st.sampled_from(self.names), min_size=1))
        arm = self.policy.select(allowed=allowed)
        assert arm.name in (allowed if allowed is not None else self.names)

    @rule(data=st.data(), reward=rewards)
    def update(self, data: st.DataObject, reward: float) -> None:
        name = data.draw(st.sampled_from(self.names))
        self.policy.update(name, reward)
        self.model[name][0] += reward
        self.model[name][1] += 1.0 - reward

    @rule()
    def add_arm(self) -> None:
        name = f"arm{self.fresh}"
        self.fresh += 1
        self.policy.add_arm(NamedArm(name))
        self.names.append(name)
        self.model[name] = [1.0, 1.0]

    @precondition(lambda self: len(self.names) > 1)
    @rule(data=st.data())
    def remove_arm(self, data: st.DataObject) -> None:
        name = data.draw(st.sampled_from(self.names))
        self.policy.remove_arm(name)
        self.names.remove(name)
        del self.model[name]

    @rule()
    def store_and_restore(self) -> None:
        twin = copy.deepcopy(self.policy)
        self.policy = policy_from_dict(json.loads(json.dumps(self.policy.to_dict())))
        assert [self.policy.select() for _ in range(4)] == [twin.select() for _ in range(4)]

    @invariant()
    def posteriors_match_the_model(self) -> None:
        assert [a.name for a in self.policy.arms] == self.names
        for name, (alpha, beta) in self.model.items():
            posterior = self.policy.posterior(name)
            assert math.isclose(posterior.alpha, alpha, rel_tol=1e-9)
            assert math.isclose(posterior.beta, beta, rel_tol=1e-9)

    @invariant()
    def propensities_sum_to_one(self) -> None:
        assert math.isclose(sum(self.policy.propensities().values()), 1.0, abs_tol=1e-9)


PolicyMachine.TestCase.settings = settings(max_examples=60, stateful_step_count=30, deadline=None)
TestPolicyMachine = PolicyMachine.TestCase
