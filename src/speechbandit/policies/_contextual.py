"""What the contextual policies share: level shares for missing variables, propensities of
Gaussian and Beta Thompson draws (exact and Monte Carlo), and a prediction value."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt

from ..checks import number
from ..context import PAPER_CONTEXT, ContextSpec
from ..errors import InvalidArgumentError, StateFormatError

FloatArray = npt.NDArray[np.float64]

#: Monte Carlo draws behind :meth:`propensities_with_error` by default: the
#: largest standard error, at a propensity of 1/2, is 0.5 / sqrt(10240) = 0.0049.
DEFAULT_SAMPLES: Final = 10_240
_SAMPLES = number(integer=True, low=2, high=10_000_000)

# Gaussian quadrature of P(arm a has the largest of independent normal draws).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
_REACH: Final = 8.5  # standard deviations kept on each side (tail 1e-17)
_STEPS: Final = np.arange(-_REACH, _REACH + 0.5, 1.0)


@attrs.frozen
class PropensityEstimate:
    """Propensities by arm name with their standard errors.

    ``samples`` is the Monte Carlo sample size (0 for an exact computation,
    whose standard errors are 0).
    """

    values: dict[str, float]
    standard_errors: dict[str, float]
    samples: int

    @property
    def exact(self) -> bool:
        """Whether the values are computed, not sampled."""
        return self.samples == 0

    @property
    def max_standard_error(self) -> float:
        """The largest standard error of any arm."""
        return max(self.standard_errors.values(), default=0.0)


@attrs.frozen
class Prediction:
    """A predicted success probability for one arm in one context, with an interval.

    ``probability`` is the posterior predictive mean, ``low`` and ``high`` the
    central ``level`` interval of the success probability; ``logit_mean`` and
    ``logit_sd`` the Gaussian posterior of its log-odds.
    """

    probability: float
    low: float
    high: float
    level: float
    logit_mean: float
    logit_sd: float


def _expit(s: float) -> float:
    if s >= 0:
        return 1.0 / (1.0 + math.exp(-s))
    e = math.exp(s)
    return e / (1.0 + e)


def predict(mean: float, variance: float, level: float) -> Prediction:
    """The :class:`Prediction` of a Gaussian log-odds posterior N(mean, variance)."""
    from scipy import special

    sd = math.sqrt(variance)
    z = float(special.ndtri(0.5 + level / 2.0))
    # MacKay's probit approximation of E[expit(s)], s ~ N(mean, variance).
    probability = _expit(mean / math.sqrt(1.0 + math.pi * variance / 8.0))
    return Prediction(
        probability, _expit(mean - z * sd), _expit(mean + z * sd), level, float(mean), sd
    )


def map_logit(mu: float, v: float, y: float) -> float:
    """The s solving ``s = mu + (y - expit(s)) v``: the MAP log-odds after one observation."""
    lo, hi = mu - v, mu + v
    s = mu
    for _ in range(60):
        p = _expit(s)
        g = s - mu - (y - p) * v
        if g > 0:
            hi = s
        else:
            lo = s
        step = g / (1.0 + p * (1.0 - p) * v)
        nxt = s - step
        if not lo <= nxt <= hi:
            nxt = 0.5 * (lo + hi)
        if abs(nxt - s) <= 1e-13 * (1.0 + abs(s)):
            return nxt
        s = nxt
    return s


def gaussian_max_propensities(means: FloatArray, sds: FloatArray) -> FloatArray:
    """P(each of independent normal draws N(means, sds**2) is the largest).

    Composite Gauss-Legendre quadrature of ``integral phi_a(s) prod_b!=a
    Phi_b(s) ds`` on panels at most one standard deviation of every arm
    wide, over the range where the maximum can lie. Accurate to about 1e-10.
    """
    from scipy import special

    k = means.size
    if k == 1:
        return np.ones(1)
    low = float(np.max(means - _REACH * sds))
    high = float(np.max(means + _REACH * sds))
    points = (means[:, None] + sds[:, None] * _STEPS).ravel()
    points = points[(points > low) & (points < high)]
    edges = np.unique(np.concatenate(([low, high], points)))
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    nodes = (mid[:, None] + half[:, None] * _GL_NODES).ravel()
    weights = (half[:, None] * _GL_WEIGHTS).ravel()
    z = (nodes[None, :] - means[:, None]) / sds[:, None]
    log_cdf = special.log_ndtr(z)
    log_pdf = -0.5 * z * z - np.log(sds)[:, None] - 0.5 * math.log(2.0 * math.pi)
    total = log_cdf.sum(axis=0)
    shares = np.exp(log_pdf + (total[None, :] - log_cdf)) @ weights
    result: FloatArray = shares / shares.sum()
    return result


def monte_carlo_propensities(
    draw: Callable[[int], FloatArray], width: int, samples: int
) -> tuple[FloatArray, FloatArray]:
    """The share of ``samples`` joint draws (``draw(n)``, shape (n, width)) each arm wins,
    and its standard error.

    The standard error is that of a binomial share, from the share smoothed
    by one win and one loss (so an arm that never won still gets an error
    that covers a small true propensity); at most ``0.5 / sqrt(samples)``.
    """
    if width == 1:
        return np.ones(1), np.zeros(1)
    winners = np.asarray(draw(samples)).argmax(axis=1)
    counts = np.bincount(winners, minlength=width).astype(np.float64)
    smoothed = (counts + 1.0) / (samples + 2.0)
    errors = np.sqrt(smoothed * (1.0 - smoothed) / samples)
    return counts / samples, errors


def check_samples(samples: object) -> int:
    return int(_SAMPLES("samples", samples))


def check_spec(spec: object) -> ContextSpec:
    if spec is None:
        return PAPER_CONTEXT
    if not isinstance(spec, ContextSpec):
        raise InvalidArgumentError(f"spec must be a ContextSpec, got {spec!r}")
    return spec


class LevelShares:
    """Per design column, how often it was 1 (or its mean) among contexts where it was known.

    Fills a missing variable's columns with the shares of its levels seen so
    far, shrunk toward the spec's default (uniform shares) by one pseudo-visitor.
    """

    def __init__(self, spec: ContextSpec) -> None:
        self.spec = spec
        d = spec.dimension
        self.sums = [0.0] * d
        self.counts = [0.0] * d

    def fill(self) -> FloatArray:
        base = self.spec.default_fill
        sums = np.asarray(self.sums, dtype=np.float64)
        counts = np.asarray(self.counts, dtype=np.float64)
        return (sums + base) / (counts + 1.0)

    def row(
        self, context: Mapping[str, object] | None
    ) -> tuple[FloatArray, list[float], list[bool]]:
        """The filled design row, and the raw row and known flags (for :meth:`add`)."""
        raw, known = self.spec.encode_known(context)
        x = np.array(raw)
        if not all(known):
            mask = ~np.array(known)
            x[mask] = self.fill()[mask]
        return x, raw, known

    def add(self, raw: list[float], known: list[bool]) -> None:
        for j, flag in enumerate(known):
            if flag and j:
                self.sums[j] += raw[j]
                self.counts[j] += 1.0

    def to_dict(self) -> dict[str, Any]:
        return {"sums": list(self.sums), "counts": list(self.counts)}

    def load(self, data: object) -> None:
        d = self.spec.dimension
        if not isinstance(data, Mapping):
            raise StateFormatError(f"stored level shares must be a mapping, got {data!r}")
        for key in ("sums", "counts"):
            values = data.get(key)
            if (
                not isinstance(values, list)
                or len(values) != d
                or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)
            ):
                raise StateFormatError(f"stored level {key} must be {d} finite numbers")
        self.sums = [float(v) for v in data["sums"]]
        self.counts = [float(v) for v in data["counts"]]
        if any(c < 0 for c in self.counts):
            raise StateFormatError("stored level counts must be >= 0")


def stored_array(state: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> FloatArray:
    try:
        values = np.array(state[key], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise StateFormatError(f"stored {key!r} is missing or not numbers: {exc}") from exc
    if values.shape != shape or not np.all(np.isfinite(values)):
        raise StateFormatError(f"stored {key!r} must be finite numbers of shape {shape}")
    return values
