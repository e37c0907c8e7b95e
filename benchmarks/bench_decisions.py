"""Select + update per decision, six arms, one decision at a time.

speechbandit ``ThompsonSampling`` against river's ``ThompsonSampling(reward_obj=proba.Beta())``,
MABWiser's ``predict`` + ``partial_fit``, and a plain loop of six scalar ``Generator.beta``
draws (the floor for one-at-a-time Python).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from _common import ARM_NAMES, ENVIRONMENT, RATES, per_decision_median, row
from speechbandit import ThompsonSampling

SECTION = "per decision (select+update, 6 arms)"


def _uniforms(n: int) -> list[float]:
    return np.random.default_rng(99).random(n).tolist()


def speechbandit_median(decisions: int) -> tuple[float, float]:
    policy = ThompsonSampling(ENVIRONMENT.arms, seed=1)
    rates = dict(zip(ENVIRONMENT.arms, RATES.tolist(), strict=True))
    u = _uniforms(decisions)

    def decide(i: int) -> None:
        arm = policy.select()
        policy.update(arm, 1.0 if u[i] < rates[arm] else 0.0)

    return per_decision_median(decide, decisions)


def reference_median(decisions: int) -> tuple[float, float]:
    rng = np.random.default_rng(1)
    beta = rng.beta
    alpha_list, beta_list = [1.0] * 6, [1.0] * 6
    rates = RATES.tolist()
    u = _uniforms(decisions)

    def decide(i: int) -> None:
        best, choice = -1.0, 0
        for k in range(6):
            draw = beta(alpha_list[k], beta_list[k])
            if draw > best:
                best, choice = draw, k
        if u[i] < rates[choice]:
            alpha_list[choice] += 1.0
        else:
            beta_list[choice] += 1.0

    return per_decision_median(decide, decisions)


def river_median(decisions: int) -> tuple[float, float]:
    from river import bandit, proba

    policy = bandit.ThompsonSampling(reward_obj=proba.Beta(), seed=1)
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    u = _uniforms(decisions)

    def decide(i: int) -> None:
        arm = policy.pull(ARM_NAMES)
        policy.update(arm, u[i] < rates[arm])

    return per_decision_median(decide, decisions)


def mabwiser_policy() -> Any:
    from mabwiser.mab import MAB, LearningPolicy

    mab = MAB(ARM_NAMES, LearningPolicy.ThompsonSampling(), seed=1)
    mab.fit(ARM_NAMES, [1, 0, 1, 0, 1, 0])  # predict needs a first fit; one pull per arm
    return mab


def mabwiser_median(decisions: int) -> tuple[float, float]:
    mab = mabwiser_policy()
    rates = dict(zip(ARM_NAMES, RATES.tolist(), strict=True))
    u = _uniforms(decisions)

    def decide(i: int) -> None:
        arm = mab.predict()
        mab.partial_fit([arm], [1 if u[i] < rates[arm] else 0])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return per_decision_median(decide, decisions, batch=20)


def run() -> list[dict[str, Any]]:
    ours, ours_mean = speechbandit_median(20_000)
    reference, _ = reference_median(20_000)
    river, _ = river_median(10_000)
    mabwiser, _ = mabwiser_median(600)
    us = 1e6
    return [
        row(
            SECTION,
            "speechbandit ThompsonSampling, median",
            ours * us,
            "us",
            target="<= 3 us",
            met=ours * us <= 3.0,
            note=f"mean {ours_mean * us:.2f} us",
        ),
        row(
            SECTION,
            "reference loop: 6 scalar Generator.beta",
            reference * us,
            "us",
            ratio=reference / ours,
            note="ratio = reference / speechbandit",
        ),
        row(
            SECTION,
            "river 0.26 ThompsonSampling(proba.Beta())",
            river * us,
            "us",
            ratio=river / ours,
            target=">= 3x",
            met=river / ours >= 3.0,
            note="ratio = river / speechbandit",
        ),
        row(
            SECTION,
            "MABWiser 2.7 predict + partial_fit",
            mabwiser * us,
            "us",
            ratio=mabwiser / ours,
            target=">= 30x",
            met=mabwiser / ours >= 30.0,
            note="ratio = MABWiser / speechbandit",
        ),
    ]
