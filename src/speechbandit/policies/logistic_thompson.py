"""Thompson sampling over a Bayesian logistic regression per arm: the paper's GLM as a learner."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from typing import Any, ClassVar, Final, Literal

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..checks import check_choice, number
from ..context import PAPER_CONTEXT, ContextSpec
from ..errors import StateFormatError
from ..protocols import Context
from ._base import (
    ArmSet,
    Seed,
    check_context,
    check_probability,
    check_reward,
    check_timestamp,
    dump_arms,
    envelope,
    load_arms,
    make_rng,
    open_envelope,
    rng_from_dict,
    rng_to_dict,
)
from ._contextual import (
    DEFAULT_SAMPLES,
    FloatArray,
    LevelShares,
    Prediction,
    PropensityEstimate,
    check_samples,
    check_spec,
    gaussian_max_propensities,
    map_logit,
    monte_carlo_propensities,
    predict,
    stored_array,
)

__all__ = ["LogisticThompson"]

Covariance = Literal["full", "diagonal"]
_PRECISION = number(low=0.0, low_open=True)
_LEVEL = number(low=0.0, high=1.0, low_open=True, high_open=True)


class LogisticThompson(ArmSet):
    """Thompson sampling from a Laplace (Gaussian) posterior of a logistic model per arm.

    Each arm ``a`` has its own logistic regression ``logit P(success) = w_a .
    x`` over the spec's design row ``x`` (:meth:`ContextSpec.encode
    <speechbandit.context.ContextSpec.encode>`: an intercept and one column per
    non-baseline level): together the paper's GLM ``arm + context +
    arm:context``. The prior is ``w_a ~ N(0, I / prior_precision)``.

    :meth:`update` is one online Laplace step (Chapelle and Li 2011): the
    exact MAP of the current Gaussian times the new observation's likelihood
    (a one-dimensional Newton solve along ``Sigma x``), then the covariance at
    that point, ``Sigma <- Sigma - c Sigma x x' Sigma / (1 + c x' Sigma x)``
    with ``c = p (1 - p)`` (Sherman-Morrison). ``covariance="diagonal"``
    keeps only the variances, as Chapelle and Li's simple version does.

    :meth:`select` draws each allowed arm's log-odds ``w_a . x`` from its
    posterior and plays the largest. Because the draws are independent
    normals, :meth:`propensities` is exact (one-dimensional quadrature).

    Forgetting, in the family of :class:`~speechbandit.ThompsonSampling`: before
    each update the played arm's evidence shrinks toward its prior, precision
    ``Lambda <- forgetting * Lambda + (1 - forgetting) * Lambda_0`` and
    information ``Lambda m <- forgetting * Lambda m`` (1 keeps everything).

    Missing variables are marginalised: their columns take the shares of
    their levels among the visitors learnt from so far (see
    :class:`~speechbandit.context.ContextSpec`). A context of ``None`` or ``{}``
    has every variable missing; the policy then chooses for the average
    visitor, and learns from it as such.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    spec : ContextSpec
        The context variables learnt from (:data:`~speechbandit.context.PAPER_CONTEXT`).
    prior_precision : float
        The precision of every weight's Gaussian prior (> 0).
    forgetting : float
        In (0, 1]: how much of the played arm's evidence an update keeps.
    covariance : {"full", "diagonal"}
        The posterior's covariance kept per arm.
    seed : int, SeedSequence, Generator or None
        Where the randomness comes from.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, LogisticThompson
    >>> from speechbandit.context import PAPER_CONTEXT
    >>> policy = LogisticThompson(SPEECH_ARMS, PAPER_CONTEXT, seed=1)
    >>> visitor = {"crowd": "no", "group": "single", "ask_direction": "no",
    ...            "motivation": "education"}
    >>> for _ in range(20):
    ...     policy.update("ND", 1.0, context=visitor)
    >>> policy.posterior("ND", visitor).probability > 0.8
    True
    >>> round(sum(policy.propensities(visitor).values()), 9)
    1.0
    """

    name: Final = "LogisticThompson"
    kind: ClassVar[str] = "logistic-thompson"

    def __init__(
        self,
        arms: Iterable[Arm],
        spec: ContextSpec = PAPER_CONTEXT,
        *,
        prior_precision: float = 1.0,
        forgetting: float = 1.0,
        covariance: Covariance = "full",
        seed: Seed = None,
    ) -> None:
        self._set_arms(arms)
        self._spec = check_spec(spec)
        self._precision = _PRECISION("prior_precision", prior_precision)
        self._forgetting = check_probability("forgetting", forgetting)
        self._covariance: Covariance = check_choice("covariance", covariance, ("full", "diagonal"))
        k, d = len(self._arms), self._spec.dimension
        self._mean = np.zeros((k, d))
        if self._covariance == "full":
            self._cov = np.tile(np.eye(d) / self._precision, (k, 1, 1))
        else:
            self._cov = np.full((k, d), 1.0 / self._precision)
        self._shares = LevelShares(self._spec)
        self._rng = make_rng(seed)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"arms": SPEECH_ARMS, "spec": PAPER_CONTEXT, "seed": 0}
        yield {
            "arms": SPEECH_ARMS,
            "spec": PAPER_CONTEXT,
            "prior_precision": 2.0,
            "forgetting": 0.97,
            "covariance": "diagonal",
            "seed": 0,
        }

    def __repr__(self) -> str:
        return (
            f"LogisticThompson(arms=[{', '.join(a.name for a in self._arms)}], "
            f"spec={self._spec!r}, "
            f"prior_precision={self._precision}, forgetting={self._forgetting}, "
            f"covariance={self._covariance!r})"
        )

    @property
    def spec(self) -> ContextSpec:
        """The context variables the policy learns from."""
        return self._spec

    @property
    def forgetting(self) -> float:
        """The forgetting factor."""
        return self._forgetting

    # -- the Gaussian log-odds of every arm ------------------------------------

    def _row(self, context: Context | None) -> FloatArray:
        check_context(context)
        return self._shares.row(context)[0]

    def _moments(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        means = self._mean @ x
        if self._covariance == "full":
            variances = (self._cov @ x) @ x
        else:
            variances = self._cov @ (x * x)
        return means, np.maximum(variances, 1e-300)

    # -- choosing -----------------------------------------------------------

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Draw each allowed arm's log-odds in ``context`` from its posterior; play the largest."""
        x = self._row(context)
        positions = self._allowed(allowed)
        means, variances = self._moments(x)
        if positions is None:
            draws = means + np.sqrt(variances) * self._rng.standard_normal(means.size)
            return self._arms[int(draws.argmax())]
        picked = np.array(positions)
        draws = means[picked] + np.sqrt(variances[picked]) * self._rng.standard_normal(picked.size)
        return self._arms[positions[int(draws.argmax())]]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The exact probability that :meth:`select` returns each arm in ``context``, by name."""
        x = self._row(context)
        positions = list(self._positions(allowed))
        means, variances = self._moments(x)
        shares = gaussian_max_propensities(means[positions], np.sqrt(variances[positions]))
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i, share in zip(positions, shares.tolist(), strict=True):
            result[self._arms[i].name] = share
        return result

    def propensities_with_error(
        self,
        context: Context | None = None,
        *,
        allowed: Iterable[Arm | str] | None = None,
        samples: int = DEFAULT_SAMPLES,
        seed: Seed = None,
    ) -> PropensityEstimate:
        """Monte Carlo propensities and their standard errors (the policy's RNG is untouched).

        The share of ``samples`` joint draws of every allowed arm's log-odds
        that each arm wins; at the default 10,240 draws every standard error
        is below 0.005. :meth:`propensities` gives the exact values (and is
        cheaper); this estimate is for checking them, and for logs that want
        the Monte Carlo figure.
        """
        x = self._row(context)
        positions = list(self._positions(allowed))
        n = check_samples(samples)
        means, variances = self._moments(x)
        mu, sd = means[positions], np.sqrt(variances[positions])
        rng = make_rng(seed)

        def draw(size: int) -> FloatArray:
            out = rng.standard_normal((size, mu.size))
            out *= sd
            out += mu
            return out

        shares, errors = monte_carlo_propensities(draw, len(positions), n)
        values = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        spread = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for j, i in enumerate(positions):
            values[self._arms[i].name] = float(shares[j])
            spread[self._arms[i].name] = float(errors[j])
        return PropensityEstimate(values, spread, n)

    # -- learning -----------------------------------------------------------

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Learn from one reward in [0, 1] that ``arm`` earned in ``context``.

        Fractional rewards (2 of 3 observers) count as the expected Bernoulli
        log-likelihood. ``timestamp`` is checked, then unused.
        """
        i = self._index(arm)
        y = check_reward(reward)
        check_context(context)
        if timestamp is not None:
            check_timestamp(timestamp)
        x, raw, known = self._shares.row(context)
        self._shares.add(raw, known)
        lam = self._forgetting
        if self._covariance == "full":
            cov, mean = self._cov[i], self._mean[i]
            if lam != 1.0:
                d = x.size
                precision = np.linalg.inv(cov)
                information = lam * (precision @ mean)
                precision = lam * precision + (1.0 - lam) * self._precision * np.eye(d)
                cov = np.linalg.inv(precision)
                cov = 0.5 * (cov + cov.T)
                mean = cov @ information
            sx = cov @ x
            mu, v = float(mean @ x), float(sx @ x)
            s = map_logit(mu, v, y)
            p = 1.0 / (1.0 + math.exp(-s)) if s >= -700 else 0.0
            c = p * (1.0 - p)
            self._mean[i] = mean + (y - p) * sx
            self._cov[i] = cov - (c / (1.0 + c * v)) * np.outer(sx, sx)
        else:
            var, mean = self._cov[i], self._mean[i]
            if lam != 1.0:
                precision = lam / var + (1.0 - lam) * self._precision
                mean = (lam / var) * mean / precision
                var = 1.0 / precision
            sx = var * x
            mu, v = float(mean @ x), float(sx @ x)
            s = map_logit(mu, v, y)
            p = 1.0 / (1.0 + math.exp(-s)) if s >= -700 else 0.0
            c = p * (1.0 - p)
            self._mean[i] = mean + (y - p) * sx
            self._cov[i] = 1.0 / (1.0 / var + c * x * x)

    # -- reading ------------------------------------------------------------

    def posterior(
        self, arm: Arm | str, context: Context | None = None, *, level: float = 0.95
    ) -> Prediction:
        """The predicted success probability of ``arm`` in ``context``, and its interval."""
        i = self._index(arm)
        checked_level = _LEVEL("level", level)
        x = self._row(context)
        means, variances = self._moments(x)
        return predict(float(means[i]), float(variances[i]), checked_level)

    def coefficients(self, arm: Arm | str) -> dict[str, tuple[float, float]]:
        """Posterior mean and standard deviation of ``arm``'s weights, by design column."""
        i = self._index(arm)
        var = np.diag(self._cov[i]) if self._covariance == "full" else self._cov[i]
        return {
            column: (float(m), float(math.sqrt(v)))
            for column, m, v in zip(self._spec.columns, self._mean[i], var, strict=True)
        }

    def best_arm(self, context: Context | None = None) -> Arm:
        """The arm of highest posterior-mean log-odds in ``context`` (the greedy choice)."""
        means, _ = self._moments(self._row(context))
        return self._arms[int(means.argmax())]

    # -- arms ---------------------------------------------------------------

    def _grow(self, arm: Arm) -> None:
        d = self._spec.dimension
        self._mean = np.vstack([self._mean, np.zeros((1, d))])
        if self._covariance == "full":
            self._cov = np.concatenate([self._cov, (np.eye(d) / self._precision)[None]])
        else:
            self._cov = np.vstack([self._cov, np.full((1, d), 1.0 / self._precision)])

    def _shrink(self, position: int) -> None:
        self._mean = np.delete(self._mean, position, axis=0)
        self._cov = np.delete(self._cov, position, axis=0)

    # -- stored form --------------------------------------------------------

    def config(self) -> dict[str, Any]:
        """What defines this policy, apart from what it has learnt (JSON-ready)."""
        return {
            "arms": dump_arms(self._arms),
            "spec": self._spec.to_dict(),
            "prior_precision": self._precision,
            "forgetting": self._forgetting,
            "covariance": self._covariance,
        }

    def to_dict(self) -> dict[str, Any]:
        """The whole policy as a JSON-ready dict, RNG state included."""
        return envelope(
            self.name,
            self.config(),
            {
                "mean": self._mean.tolist(),
                "covariance": self._cov.tolist(),
                "level_shares": self._shares.to_dict(),
                "rng": rng_to_dict(self._rng),
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> LogisticThompson:
        """Rebuild a policy from :meth:`to_dict`; it continues exactly where it was."""
        config, state = open_envelope(data, cls.name)
        arms = load_arms(config.get("arms"))
        try:
            policy = cls(
                arms,
                ContextSpec.from_dict(config["spec"]),
                prior_precision=config["prior_precision"],
                forgetting=config["forgetting"],
                covariance=config["covariance"],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise StateFormatError(f"malformed stored LogisticThompson config: {exc}") from exc
        k, d = len(arms), policy._spec.dimension
        policy._mean = stored_array(state, "mean", (k, d))
        shape = (k, d, d) if policy._covariance == "full" else (k, d)
        policy._cov = stored_array(state, "covariance", shape)
        policy._shares.load(state.get("level_shares"))
        policy._rng = rng_from_dict(state.get("rng", {}))
        return policy
