"""Thompson sampling over a Bayesian logistic regression per arm: the paper's GLM as a learner."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from typing import Any, ClassVar, Literal

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..checks import check_choice, number
from ..context import PAPER_CONTEXT, ContextSpec
from ..protocols import Context
from ._base import (
    FORGETTING,
    ArmSet,
    Seed,
    check_context,
    check_reward,
    check_timestamp,
    make_rng,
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
from ._registry import PolicyTags

__all__ = ["LogisticThompson"]

Covariance = Literal["diagonal", "full"]
_PRECISION = number(low=0.0, low_open=True)
_LEVEL = number(low=0.0, high=1.0, low_open=True, high_open=True)


_EXPLORATION = number(low=0.0, low_open=True)


class LogisticThompson(ArmSet):
    """Thompson sampling from a Laplace (Gaussian) posterior of the paper's GLM.

    The log-odds of success of arm ``a`` for a visitor with design row ``x``
    (:meth:`ContextSpec.encode <speechbandit.context.ContextSpec.encode>`: an
    intercept and one column per non-baseline level) is ``(g + b_a) . x``:
    ``g`` is shared by every arm (the intercept and the context's main
    effects) and ``b_a`` is the arm's own offset (its main effect and its
    arm x context interactions). That is the GLM ``arm + context +
    arm:context`` with the paper's context baselines; the arms are coded
    symmetrically, each with its own offset, so arms can be added and removed.
    The prior is Gaussian with mean 0: precision ``prior_precision`` on the
    shared weights and the arms' intercept offsets, ``interaction_precision``
    on the arms' context offsets (interactions are shrunk harder: the crowd's
    lesson about a context is shared until an arm's own evidence departs from
    it).

    :meth:`update` is one online Laplace step (Chapelle and Li 2011): the
    exact MAP of the current Gaussian times the new observation's likelihood
    (a one-dimensional Newton solve), then the precision at that point plus
    ``p (1 - p) z z'`` for the observation's design row ``z``.
    ``covariance="diagonal"`` keeps only the variances (Chapelle and Li's
    version, the default); ``"full"`` keeps the whole covariance (a rank-one
    update). On the paper's contextual environment the full covariance did
    not lower regret and costs more per decision (docs/benchmarks.md).

    :meth:`select` draws the weights from the posterior, with standard
    deviations scaled by ``exploration`` (1 is textbook Thompson sampling;
    Chapelle and Li also found a smaller scale better), and plays the allowed
    arm of largest log-odds. With a diagonal covariance the shared part adds
    the same to every arm, so only the arms' own offsets decide, and the
    draws are independent normals: :meth:`propensities` is exact (quadrature).
    With ``covariance="full"`` the arms' draws are correlated and
    :meth:`propensities` is a Monte Carlo estimate (10,240 draws, seeded by the
    state, so the same state gives the same answer; its standard errors, all
    below 0.005, come from :meth:`propensities_with_error`).

    Forgetting, in the family of :class:`~speechbandit.ThompsonSampling`'s
    ``discount="all"``: before each update every weight's evidence shrinks
    toward the prior, precision ``Lambda <- forgetting * Lambda + (1 -
    forgetting) * Lambda_0`` and information ``Lambda m <- forgetting *
    Lambda m`` (1 keeps everything).

    Missing variables are marginalised: their columns take the shares of
    their levels among the visitors learnt from so far (see
    :class:`~speechbandit.context.ContextSpec`). A context of ``None`` or ``{}``
    has every variable missing; the policy then chooses for the average
    visitor, and learns from the reward as such.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    spec : ContextSpec
        The context variables learnt from (:data:`~speechbandit.context.PAPER_CONTEXT`).
    prior_precision : float
        Prior precision of the shared weights and of the arms' intercepts (> 0).
    forgetting : float
        In (0, 1]: how much of the evidence an update keeps.
    interaction_precision : float
        Prior precision of each arm's context offsets (> 0).
    exploration : float
        The scale of the posterior's standard deviation in the draws (> 0).
    covariance : {"diagonal", "full"}
        The posterior's covariance.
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

    kind: ClassVar[str] = "logistic-thompson"
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(contextual=True, forgetting=True)

    def __init__(
        self,
        arms: Iterable[Arm],
        spec: ContextSpec = PAPER_CONTEXT,
        *,
        prior_precision: float = 1.0,
        interaction_precision: float = 4.0,
        exploration: float = 0.5,
        forgetting: float = 1.0,
        covariance: Covariance = "diagonal",
        seed: Seed = None,
    ) -> None:
        self._set_arms(arms)
        self._spec = check_spec(spec)
        self._precision = _PRECISION("prior_precision", prior_precision)
        self._interaction = _PRECISION("interaction_precision", interaction_precision)
        self._exploration = _EXPLORATION("exploration", exploration)
        self._forgetting = FORGETTING("forgetting", forgetting)
        self._covariance: Covariance = check_choice("covariance", covariance, ("diagonal", "full"))
        d = self._spec.dimension
        self._shared0 = np.full(d, self._precision)
        self._arm0 = np.full(d, self._interaction)
        self._arm0[0] = self._precision
        blocks = len(self._arms) + 1
        # Block 0: the shared weights g; block j: arm j - 1's offsets b.
        self._mean = np.zeros((blocks, d))
        if self._covariance == "full":
            self._cov = np.diag(1.0 / self._prior_precisions(blocks).ravel())
        else:
            self._cov = 1.0 / self._prior_precisions(blocks)
        self._shares = LevelShares(self._spec)
        self._rng = make_rng(seed)

    def _prior_precisions(self, blocks: int) -> FloatArray:
        return np.vstack([self._shared0] + [self._arm0] * (blocks - 1))

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        yield {"arms": SPEECH_ARMS, "spec": PAPER_CONTEXT, "seed": 0}
        yield {
            "arms": SPEECH_ARMS,
            "spec": PAPER_CONTEXT,
            "prior_precision": 2.0,
            "forgetting": 0.97,
            "exploration": 1.0,
            "covariance": "full",
            "seed": 0,
        }

    def __repr__(self) -> str:
        return (
            f"LogisticThompson(arms=[{', '.join(a.name for a in self._arms)}], "
            f"spec={self._spec!r}, prior_precision={self._precision}, "
            f"forgetting={self._forgetting}, interaction_precision={self._interaction}, "
            f"exploration={self._exploration}, covariance={self._covariance!r})"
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

    def _offsets(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Diagonal covariance: mean and variance of each arm's own offset ``b_a . x``."""
        return self._mean[1:] @ x, np.maximum(self._cov[1:] @ (x * x), 1e-300)

    def _scores(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Full covariance: mean and covariance matrix of the arms' own offsets ``b_a . x``.

        The shared part ``g . x`` adds the same to every arm, so it never
        changes which arm has the largest draw, correlated or not.
        """
        d, k = x.size, len(self._arms)
        spread = self._cov[d:, d:].reshape(k * d, k, d) @ x  # (k d, k)
        covariance: FloatArray = x @ spread.reshape(k, d, k)
        return self._mean[1:] @ x, covariance

    def _full_draws(
        self, x: FloatArray, positions: list[int], rng: np.random.Generator, size: int | None
    ) -> FloatArray:
        means, covariance = self._scores(x)
        if len(positions) < len(self._arms):
            means = means[positions]
            covariance = covariance[np.ix_(positions, positions)]
        from scipy.linalg import lapack

        factor, info = lapack.dpotrf(covariance, lower=1, clean=1)
        if info:  # not numerically positive definite: a little jitter
            jitter = 1e-10 * max(1.0, float(np.trace(covariance)))
            factor = np.linalg.cholesky(covariance + jitter * np.eye(len(positions)))
        shape = (len(positions),) if size is None else (size, len(positions))
        z = rng.standard_normal(shape)
        out: FloatArray = means + self._exploration * (z @ factor.T)
        return out

    # -- choosing -----------------------------------------------------------

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Draw the weights from the posterior; play the allowed arm of largest log-odds."""
        x = self._row(context)
        positions = self._allowed(allowed)
        if self._covariance == "full":
            chosen = list(range(len(self._arms))) if positions is None else positions
            draws = self._full_draws(x, chosen, self._rng, None)
            return self._arms[chosen[int(draws.argmax())]]
        means, variances = self._offsets(x)
        scale = self._exploration
        if positions is None:
            draws = means + scale * np.sqrt(variances) * self._rng.standard_normal(means.size)
            return self._arms[int(draws.argmax())]
        picked = np.array(positions)
        noise = self._rng.standard_normal(picked.size)
        draws = means[picked] + scale * np.sqrt(variances[picked]) * noise
        return self._arms[positions[int(draws.argmax())]]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The probability that :meth:`select` returns each arm in ``context``, by arm name.

        Exact with a diagonal covariance; a Monte Carlo estimate (seeded by
        the state) with a full one.
        """
        if self._covariance == "full":
            digest = hashlib.blake2b(self._mean.tobytes() + self._cov.tobytes(), digest_size=8)
            seed = int.from_bytes(digest.digest(), "little")
            return self.propensities_with_error(context, allowed=allowed, seed=seed).values
        x = self._row(context)
        positions = list(self._positions(allowed))
        means, variances = self._offsets(x)
        shares = gaussian_max_propensities(
            means[positions], self._exploration * np.sqrt(variances[positions])
        )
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

        The share of ``samples`` draws, made as :meth:`select` makes them, that
        each arm wins; at the default 10,240 draws every standard error is
        below 0.005.
        """
        x = self._row(context)
        positions = list(self._positions(allowed))
        n = check_samples(samples)
        rng = make_rng(seed)
        if self._covariance == "full":

            def draw(size: int) -> FloatArray:
                return self._full_draws(x, positions, rng, size)

        else:
            means, variances = self._offsets(x)
            mu = means[positions]
            sd = self._exploration * np.sqrt(variances[positions])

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
        blocks = len(self._arms) + 1
        d = x.size
        if self._covariance == "full":
            cov: Any = self._cov
            mean: Any = self._mean.ravel()
            if lam != 1.0:
                prior = self._prior_precisions(blocks).ravel()
                precision = np.linalg.inv(cov)
                information = lam * (precision @ mean)
                precision = lam * precision + np.diag((1.0 - lam) * prior)
                cov = np.linalg.inv(precision)
                cov = 0.5 * (cov + cov.T)
                mean = cov @ information
            own = slice((i + 1) * d, (i + 2) * d)
            sz = cov[:, :d] @ x + cov[:, own] @ x
            mu = float(mean[:d] @ x + mean[own] @ x)
            v = float(sz[:d] @ x + sz[own] @ x)
            s = map_logit(mu, v, y)
            p = 1.0 / (1.0 + math.exp(-s)) if s >= -700 else 0.0
            c = p * (1.0 - p)
            if lam == 1.0:  # in place: every check has passed, nothing below can fail
                mean = self._mean.reshape(-1)
            mean += (y - p) * sz
            self._mean = mean.reshape(blocks, d)
            cov -= np.multiply.outer((c / (1.0 + c * v)) * sz, sz)
            self._cov = cov
            return
        var: Any = self._cov
        mean = self._mean
        if lam != 1.0:
            precision = lam / var + (1.0 - lam) * self._prior_precisions(blocks)
            mean = (lam / var) * mean / precision
            var = 1.0 / precision
        shared, own = var[0] * x, var[i + 1] * x
        mu = float((mean[0] + mean[i + 1]) @ x)
        v = float(shared @ x + own @ x)
        s = map_logit(mu, v, y)
        p = 1.0 / (1.0 + math.exp(-s)) if s >= -700 else 0.0
        c = p * (1.0 - p)
        if lam == 1.0:  # in place: every check has passed, nothing below can fail
            mean, var = self._mean, self._cov
        mean[0] += (y - p) * shared
        mean[i + 1] += (y - p) * own
        square = c * x * x
        var[0] = 1.0 / (1.0 / var[0] + square)
        var[i + 1] = 1.0 / (1.0 / var[i + 1] + square)
        self._mean, self._cov = mean, var

    # -- reading ------------------------------------------------------------

    def _log_odds(self, i: int, x: FloatArray) -> tuple[float, float]:
        mean = float((self._mean[0] + self._mean[i + 1]) @ x)
        if self._covariance == "full":
            d = x.size
            z = np.zeros(self._cov.shape[0])
            z[:d] = x
            z[(i + 1) * d : (i + 2) * d] = x
            return mean, float(z @ self._cov @ z)
        return mean, float((self._cov[0] + self._cov[i + 1]) @ (x * x))

    def posterior(
        self, arm: Arm | str, context: Context | None = None, *, level: float = 0.95
    ) -> Prediction:
        """The predicted success probability of ``arm`` in ``context``, and its interval."""
        i = self._index(arm)
        checked_level = _LEVEL("level", level)
        mean, variance = self._log_odds(i, self._row(context))
        return predict(mean, max(variance, 1e-300), checked_level)

    def coefficients(self, arm: Arm | str) -> dict[str, tuple[float, float]]:
        """Posterior mean and standard deviation of ``arm``'s weights ``g + b_a``, by column."""
        i = self._index(arm)
        d = self._spec.dimension
        if self._covariance == "full":
            diag = np.diag(self._cov).reshape(-1, d)
            cross = np.diag(self._cov[:d, (i + 1) * d : (i + 2) * d])
            var = diag[0] + diag[i + 1] + 2.0 * cross
        else:
            var = self._cov[0] + self._cov[i + 1]
        mean = self._mean[0] + self._mean[i + 1]
        return {
            column: (float(m), float(math.sqrt(max(v, 0.0))))
            for column, m, v in zip(self._spec.columns, mean, var, strict=True)
        }

    def best_arm(self, context: Context | None = None) -> Arm:
        """The arm of highest posterior-mean log-odds in ``context`` (the greedy choice)."""
        x = self._row(context)
        return self._arms[int((self._mean[1:] @ x).argmax())]

    # -- arms ---------------------------------------------------------------

    def _grow(self, arm: Arm) -> None:
        d = self._spec.dimension
        self._mean = np.vstack([self._mean, np.zeros((1, d))])
        if self._covariance == "full":
            size = self._cov.shape[0]
            grown = np.zeros((size + d, size + d))
            grown[:size, :size] = self._cov
            grown[size:, size:] = np.diag(1.0 / self._arm0)
            self._cov = grown
        else:
            self._cov = np.vstack([self._cov, 1.0 / self._arm0[None]])

    def _shrink(self, position: int) -> None:
        d = self._spec.dimension
        self._mean = np.delete(self._mean, position + 1, axis=0)
        if self._covariance == "full":
            keep = np.r_[0 : (position + 1) * d, (position + 2) * d : self._cov.shape[0]]
            self._cov = self._cov[np.ix_(keep, keep)]
        else:
            self._cov = np.delete(self._cov, position + 1, axis=0)

    # -- stored form --------------------------------------------------------

    @property
    def prior_precision(self) -> float:
        """Prior precision of the shared weights and the arms' intercepts."""
        return self._precision

    @property
    def interaction_precision(self) -> float:
        """Prior precision of each arm's context offsets."""
        return self._interaction

    @property
    def exploration(self) -> float:
        """The scale of the posterior's standard deviation in the draws."""
        return self._exploration

    @property
    def covariance(self) -> Covariance:
        """The posterior's covariance: ``"diagonal"`` or ``"full"``."""
        return self._covariance

    def _state(self) -> dict[str, Any]:
        return {
            "mean": self._mean.tolist(),
            "covariance": self._cov.tolist(),
            "level_shares": self._shares.to_dict(),
            "rng": rng_to_dict(self._rng),
        }

    def _load_state(self, state: Mapping[str, Any]) -> None:
        blocks, d = len(self._arms) + 1, self._spec.dimension
        self._mean = stored_array(state, "mean", (blocks, d))
        shape = (blocks * d, blocks * d) if self._covariance == "full" else (blocks, d)
        self._cov = stored_array(state, "covariance", shape)
        self._shares.load(state.get("level_shares"))
        self._rng = rng_from_dict(state.get("rng", {}))
