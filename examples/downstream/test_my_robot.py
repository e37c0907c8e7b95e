"""The downstream project's tests: speechbandit's kit checks its policy and reward source."""

from __future__ import annotations

from hypothesis import given
from my_robot import EpsilonGreedy, Thumbs

from speechbandit import SPEECH_ARMS
from speechbandit.testing import check_policy, check_reward_source
from speechbandit.testing import strategies as sbst


def test_epsilon_greedy_obeys_the_policy_laws() -> None:
    report = check_policy(lambda seed: EpsilonGreedy(SPEECH_ARMS, floor=0.1, seed=seed))
    print(report)  # which laws ran, and which do not apply (it is not a PersistentPolicy)
    assert report["propensities match selection frequencies"].outcome == "passed"


def test_thumbs_obey_the_reward_source_laws() -> None:
    check_reward_source(Thumbs(), ["up", "down", "skip", None], malformed=["sideways", 1, True])


@given(stream=sbst.reward_streams(kind="binary"))
def test_every_arm_keeps_a_floor(stream: list[object]) -> None:
    policy = EpsilonGreedy(SPEECH_ARMS, floor=0.1, seed=0)
    for reward in stream:
        arm = policy.select()
        if reward is not sbst.NO_REWARD:
            policy.update(arm, reward)
    assert min(policy.propensities().values()) >= 0.1 / len(SPEECH_ARMS) - 1e-12
