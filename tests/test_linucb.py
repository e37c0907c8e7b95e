"""LinUCB against a direct transcription of Li et al. (2010), Algorithm 1."""

from __future__ import annotations

import json
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, LinUCB, policy_from_dict
from speechbandit.context import PAPER_CONTEXT

NAMES = [a.name for a in SPEECH_ARMS]
LEVELS = {name: PAPER_CONTEXT.levels(name) for name in PAPER_CONTEXT.names}
full_contexts = st.fixed_dictionaries({n: st.sampled_from(v) for n, v in LEVELS.items()})


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(full_contexts, st.sampled_from(NAMES), st.floats(0, 1)), max_size=30),
    full_contexts,
    st.floats(0.0, 3.0),
    st.floats(0.1, 5.0),
)
def test_the_index_is_li_et_al_algorithm_1(history, context, alpha, ridge) -> None:  # type: ignore[no-untyped-def]
    policy = LinUCB(SPEECH_ARMS, alpha=alpha, ridge=ridge, seed=0)
    d = PAPER_CONTEXT.dimension
    a = {n: ridge * np.eye(d) for n in NAMES}
    b = {n: np.zeros(d) for n in NAMES}
    for c, arm, reward in history:
        policy.update(arm, reward, context=c)
        x = PAPER_CONTEXT.encode(c)
        a[arm] += np.outer(x, x)
        b[arm] += reward * x
    x = PAPER_CONTEXT.encode(context)
    index = {}
    for n in NAMES:
        theta = np.linalg.solve(a[n], b[n])
        index[n] = theta @ x + alpha * math.sqrt(x @ np.linalg.solve(a[n], x))
        assert math.isclose(policy.estimate(n, context), theta @ x, abs_tol=1e-9)
    top = max(index.values())
    leaders = {n for n, v in index.items() if v >= top - 1e-7}
    shares = policy.propensities(context)
    assert {n for n, s in shares.items() if s > 0} <= leaders
    assert math.isclose(sum(shares.values()), 1.0)


def test_ties_are_broken_at_random() -> None:
    policy = LinUCB(SPEECH_ARMS, seed=2)
    counts = Counter(policy.select({"crowd": "yes"}).name for _ in range(3000))
    assert set(counts) == set(NAMES)
    assert all(abs(v / 3000 - 1 / 6) < 0.04 for v in counts.values())
    assert policy.propensities({"crowd": "yes"}) == dict.fromkeys(NAMES, 1 / 6)
    estimate = policy.propensities_with_error({"crowd": "yes"}, allowed=["SC", "FD"])
    assert estimate.exact and estimate.values["SC"] == 0.5 and estimate.max_standard_error == 0


def test_it_learns_the_best_arm_per_context() -> None:
    policy = LinUCB(SPEECH_ARMS, seed=1)
    rng = np.random.default_rng(1)
    for _ in range(1500):
        group = "single" if rng.random() < 0.5 else "group"
        arm = policy.select({"group": group})
        best = "ND" if group == "single" else "FC"
        policy.update(
            arm, float(rng.random() < (0.8 if arm.name == best else 0.4)), context={"group": group}
        )
    assert policy.best_arm({"group": "single"}).name == "ND"
    assert policy.best_arm({"group": "group"}).name == "FC"


@pytest.mark.parametrize("kwargs", [{"alpha": -1}, {"ridge": 0}, {"spec": 3}])
def test_bad_parameters_are_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(InvalidArgumentError):
        LinUCB(SPEECH_ARMS, **kwargs)  # type: ignore[arg-type]


def test_kind_and_stored_form() -> None:
    policy = LinUCB(SPEECH_ARMS, alpha=0.3, seed=4)
    assert policy.kind == "linucb"
    for t in range(25):
        policy.update(NAMES[t % 6], float(t % 3 == 0), context={"crowd": "yes" if t % 2 else "no"})
    clone = policy_from_dict(json.loads(json.dumps(policy.to_dict())))
    assert clone.to_dict() == policy.to_dict()
    assert [clone.select({"crowd": "no"}).name for _ in range(20)] == [
        policy.select({"crowd": "no"}).name for _ in range(20)
    ]
