"""speechbandit.testing catches what it claims to: a broken policy for every law fails it."""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pytest

from speechbandit import SPEECH_ARMS, Arm, ThompsonSampling, Uniform
from speechbandit.testing import POLICY_LAWS, ConformanceError, check_policy


class NoPropensities:
    """Chooses and learns, but cannot say how likely each choice is."""

    def __init__(self, seed: int) -> None:
        self.arms = SPEECH_ARMS
        self.rng = np.random.default_rng(seed)

    def select(self, context: Any = None, *, allowed: Any = None) -> Arm:
        return SPEECH_ARMS[int(self.rng.integers(6))]

    def update(self, arm: Any, reward: float, **options: Any) -> None:
        pass


class IgnoresAllowed(ThompsonSampling):
    def select(self, context: Any = None, *, allowed: Iterable[Any] | None = None) -> Arm:
        self.propensities(context, allowed=allowed)  # still refuses what is malformed
        return super().select(context)


class Unseeded(ThompsonSampling):
    def select(self, context: Any = None, *, allowed: Iterable[Any] | None = None) -> Arm:
        self._rng = np.random.default_rng()  # fresh OS entropy: the seed is lost
        return super().select(context, allowed=allowed)


class LearnsBeforeChecking(ThompsonSampling):
    def update(self, arm: Any, reward: Any, **options: Any) -> None:
        if arm in self._by_name:
            self._alpha[self._by_name[arm]] += 0.5  # the state moves, then the check raises
        super().update(arm, reward, **options)


class OnlyArmsLearn(ThompsonSampling):
    def update(self, arm: Any, reward: float, **options: Any) -> None:
        if isinstance(arm, str):
            super().update(arm, 1.0 - reward, **options)  # a name is read the wrong way round
        else:
            super().update(arm, reward, **options)


class MeansAsPropensities(ThompsonSampling):
    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        super().propensities(context, allowed=allowed)
        return {name: b.mean for name, b in self.posteriors().items()}  # not a distribution


class ClaimsUniform(ThompsonSampling):
    def propensities(self, context: Any = None, *, allowed: Any = None) -> dict[str, float]:
        shares = super().propensities(context, allowed=allowed)
        support = [n for n, p in shares.items() if allowed is None or n in allowed]
        return {n: (1 / len(support) if n in support else 0.0) for n in shares}


class ForgetsItsRng(ThompsonSampling):
    def to_dict(self) -> dict[str, Any]:
        stored = super().to_dict()
        stored["state"]["rng"] = ThompsonSampling(self.arms, seed=0).to_dict()["state"]["rng"]
        return stored


class CopiesFresh(ThompsonSampling):
    def __deepcopy__(self, memo: dict[int, Any]) -> CopiesFresh:
        return CopiesFresh(self.arms, seed=0)  # forgets what it learnt


class DuplicateArms(ThompsonSampling):
    def add_arm(self, arm: Arm, prior: Any = None) -> None:
        if arm.name in self._by_name:
            self._alpha[self._by_name[arm.name]] += 1.0  # "adds" it by changing the old one
            return
        super().add_arm(arm, prior)


class DoubleCounts(ThompsonSampling):
    def update(self, arm: Any, reward: Any, **options: Any) -> None:
        super().update(arm, reward, **options)
        if reward == 1.0:
            super().update(arm, reward, **options)


class ForgetsOnlySuccesses(ThompsonSampling):
    def update(self, arm: Any, reward: Any, **options: Any) -> None:
        beta = self.posterior(arm).beta
        super().update(arm, reward, **options)
        self._beta[self._index(arm)] = beta + 1.0 - reward  # beta never forgets


class WallClockBlind(ThompsonSampling):
    def update(self, arm: Any, reward: Any, **options: Any) -> None:
        options.pop("timestamp", None)  # uses "now": the log's time is lost
        super().update(arm, reward, **options)


def thompson(cls: type, **options: Any) -> Callable[..., Any]:
    return lambda *, seed: cls(SPEECH_ARMS, seed=seed, **options)


#: For each law, a policy that breaks it (and only what that law checks).
BROKEN: dict[str, Callable[..., Any]] = {
    "is a policy": NoPropensities,
    "selections are arms of the policy and of allowed": thompson(IgnoresAllowed),
    "same seed, same sequence": thompson(Unseeded),
    "refused calls change nothing": thompson(LearnsBeforeChecking),
    "update by name equals update by arm": thompson(OnlyArmsLearn),
    "propensities are a distribution over the arms": thompson(MeansAsPropensities),
    "propensities match selection frequencies": thompson(ClaimsUniform),
    "to_dict/from_dict continues exactly": thompson(ForgetsItsRng),
    "pickle and deepcopy continue exactly": thompson(CopiesFresh),
    "arms can be added and removed": thompson(DuplicateArms),
    "conjugate update": thompson(DoubleCounts),
    "forgetting update": thompson(ForgetsOnlySuccesses, forgetting=0.8),
    "half-life forgetting": thompson(WallClockBlind, half_life=3600.0),
}


def test_every_law_has_a_broken_policy() -> None:
    assert list(BROKEN) == list(POLICY_LAWS)


@pytest.mark.parametrize("law", POLICY_LAWS)
def test_a_broken_policy_fails_its_law(law: str) -> None:
    """The law fails, with the smallest counterexample; check_policy raises ConformanceError."""
    with pytest.raises(ConformanceError) as caught:
        check_policy(BROKEN[law], laws=[law])
    (result,) = caught.value.report.results
    assert result.law == law and result.outcome == "failed", result
    assert result.detail.splitlines()[0] in str(caught.value)


def test_a_failure_names_the_smallest_counterexample() -> None:
    """Hypothesis shrinks: refusing nothing after no rounds is the example reported."""
    law = "refused calls change nothing"
    report = check_policy(BROKEN[law], laws=[law], raise_on_failure=False)
    detail = report[law].detail
    assert "Failing test case" in detail or "Falsifying example" in detail
    assert "rounds=[]" in detail


def test_a_sound_policy_passes_and_the_report_lists_every_law() -> None:
    report = check_policy(lambda *, seed: Uniform(SPEECH_ARMS, seed=seed))
    assert report.ok and report.laws == POLICY_LAWS
    assert {r.law for r in report.results if r.outcome == "skipped"} == {
        "conjugate update",
        "forgetting update",
        "half-life forgetting",
    }
    assert str(report).startswith("Uniform: 10 passed, 0 failed, 3 skipped")


def test_an_unknown_law_is_an_error() -> None:
    from speechbandit import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match="unknown laws"):
        check_policy(thompson(ThompsonSampling), laws=["be nice"])


def test_contexts_come_from_the_policy_spec() -> None:
    """A policy with a context_spec is decided in contexts drawn from it."""
    seen: list[Any] = []

    class Spec:
        variables = {"crowd": ("no", "yes"), "noise": ("quiet", "loud")}

    class Contextual(ThompsonSampling):
        context_spec = Spec()

        def select(self, context: Any = None, *, allowed: Any = None) -> Arm:
            seen.append(copy.deepcopy(context))
            return super().select(context, allowed=allowed)

    check_policy(thompson(Contextual), laws=["selections are arms of the policy and of allowed"])
    drawn = [c for c in seen if c]
    assert drawn and all(set(c) <= {"crowd", "noise"} for c in drawn)
    assert {c.get("crowd") for c in drawn} >= {"no", "yes"}


def test_the_plugin_loads_without_hypothesis_and_the_kit_names_the_extra() -> None:
    """pytest loads the plugin wherever speechbandit is installed: it must not need the extra."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['hypothesis'] = None\n"
        "import speechbandit.testing.plugin\n"
        "try:\n"
        "    from speechbandit.testing import check_policy\n"
        "except ImportError as exc:\n"
        "    print(exc)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "extra 'test': pip install '.[test]'" in done.stdout
