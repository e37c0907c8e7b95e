"""Per-arm predicted success of a contextual policy, for people: ``ledger show`` and the console.

A context-free Bayesian policy shows its Beta posteriors; a contextual one
(``logistic-thompson``, ``stratified-thompson``, ``linucb``) has none to
show, only a prediction per arm *in a context*. :func:`predictions` gives it
for a chosen context, or, with ``context=None``, for the visitor mix seen so
far (the policy fills each unknown variable with the shares of its levels
among the visitors it has learnt from; the stratified policy pools every
stratum).

Examples
--------
>>> from speechbandit import SPEECH_ARMS, LogisticThompson, PAPER_CONTEXT
>>> policy = LogisticThompson(SPEECH_ARMS[:2], PAPER_CONTEXT, seed=1)
>>> for _ in range(20):
...     policy.update("SC", 1.0, context={"crowd": "yes"})
>>> found = predictions(policy, {"crowd": "yes"})
>>> found.method.split(":")[0], rounded(found.arms["SC"].probability) > rounded(found.arms["SD"].probability)
('logistic posterior predictive', True)
>>> rounded(2 / 3), rounded(1.0), rounded(0.5)
('0.667', '1', '0.5')
"""  # noqa: E501

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import attrs

__all__ = ["ArmPrediction", "Predictions", "predictions", "rounded"]


@attrs.frozen
class ArmPrediction:
    """One arm's predicted success probability and its central interval."""

    probability: float
    low: float
    high: float


@attrs.frozen
class Predictions:
    """Every arm's prediction in one context, and how it was made."""

    #: How the numbers were computed, in words.
    method: str
    #: The context predicted for (empty: the visitor mix so far).
    context: Mapping[str, Any]
    #: By arm name.
    arms: Mapping[str, ArmPrediction]
    level: float = 0.95


def rounded(value: float, digits: int = 3) -> str:
    """``value`` for people: at most ``digits`` decimals, no trailing zeros (``0.667``, ``1``)."""
    if not math.isfinite(value):
        return str(value)
    text = f"{value:.{digits}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _contextual(policy: Any) -> Any:
    inner = getattr(policy, "policy", None)  # ColdStart wraps a policy
    return inner if inner is not None and hasattr(policy, "pulls_per_arm") else policy


def predictions(
    policy: Any, context: Mapping[str, Any] | None = None, *, level: float = 0.95
) -> Predictions | None:
    """Per-arm predicted success of a contextual ``policy`` in ``context`` (None: the mix).

    Returns None for a policy that is not contextual (its posteriors say it
    all). Bad context values raise the policy's :class:`~speechbandit.errors.ContextError`.
    """
    from .policies.linucb import LinUCB
    from .policies.logistic_thompson import LogisticThompson
    from .policies.stratified_thompson import StratifiedThompson

    inner = _contextual(policy)
    chosen = dict(context or {})
    arms = [arm.name for arm in inner.arms] if hasattr(inner, "arms") else []
    if isinstance(inner, LogisticThompson):
        found = {}
        for name in arms:
            p = inner.posterior(name, chosen or None, level=level)
            found[name] = ArmPrediction(p.probability, p.low, p.high)
        method = "logistic posterior predictive: P(success) and its interval"
        return Predictions(method, chosen, found, level)
    if isinstance(inner, StratifiedThompson):
        posteriors = inner.posteriors(chosen or None)
        found = {
            name: ArmPrediction(beta.mean, *beta.interval(level))
            for name, beta in posteriors.items()
        }
        method = "Beta posterior of the visitor's stratum (every stratum pooled for the mix)"
        return Predictions(method, chosen, found, level)
    if isinstance(inner, LinUCB):
        from scipy import special

        z = float(special.ndtri(0.5 + level / 2.0))
        x = inner._shares.row(chosen or None)[0]
        found = {}
        for i, name in enumerate(arms):
            estimate = inner.estimate(name, chosen or None)
            # Ridge regression's interval with the noise of a 0/1 reward at most 0.5.
            half = z * 0.5 * math.sqrt(max(float((inner._inverse[i] @ x) @ x), 0.0))
            found[name] = ArmPrediction(
                estimate, max(0.0, estimate - half), min(1.0, estimate + half)
            )
        method = "ridge estimate, interval for 0/1 rewards (noise sd at most 0.5)"
        return Predictions(method, chosen, found, level)
    return None
