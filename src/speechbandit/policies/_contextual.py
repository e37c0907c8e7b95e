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

# Genz's algorithm for correlated Gaussian draws: a rank-1 (Richtmyer) lattice
# rule, extensible (the first n points of 2n are the n), periodised by the
# baker's transform, under _SHIFTS random shifts drawn once from a fixed seed
# (so the same input always gives the same answer).
_PRIMES: Final = (2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37, 41, 43, 47, 53, 59, 61, 67, 71,
                  73, 79, 83, 89, 97, 101, 103, 107, 109, 113, 127, 131, 137, 139, 149, 151,
                  157, 163, 167, 173, 179, 181, 191, 193, 197, 199, 211, 223, 227, 229, 233,
                  239, 241, 251, 257, 263, 269, 271, 277, 281, 283, 293, 307, 311)  # fmt: skip
_LATTICE: Final = np.sqrt(np.array(_PRIMES, dtype=np.float64)) % 1.0
_SHIFTS: Final = 8
_SHIFT_TABLE: Final = np.random.default_rng(0x5EED_BA4D).random((_SHIFTS, len(_PRIMES)))
#: The most arms :func:`correlated_max_propensities` takes (the lattice's dimension + 2).
MAX_GENZ_ARMS: Final = len(_PRIMES) + 2
#: Student's t quantile 0.995 with 7 degrees of freedom: 3.5 standard errors over
#: the 8 shifts bound the error with 99 % confidence.
_BOUND: Final = 3.4995
#: Accuracy the correlated propensities are computed to: an error bound of 1 %
#: of the value, or 1e-6 absolute (so 1 % relative down to 1e-4).
RELATIVE_ACCURACY: Final = 0.01
ABSOLUTE_ACCURACY: Final = 1e-6
_FIRST_POINTS: Final = 32
_MAX_POINTS: Final = 1 << 14


@attrs.frozen
class PropensityEstimate:
    """Propensities by arm name with their standard errors (or error bounds).

    ``method`` says how they were found: ``"monte-carlo"`` (``samples``
    draws; ``standard_errors`` are binomial standard errors), ``"genz"``
    (Genz's algorithm on ``samples`` lattice points per arm;
    ``standard_errors`` are its error bounds, 99 % confidence),
    ``"quadrature"`` or ``"exact"`` (computed; errors 0). By default
    ``"monte-carlo"`` when ``samples`` is positive, else ``"exact"``.
    """

    values: dict[str, float]
    standard_errors: dict[str, float]
    samples: int
    method: str = attrs.field(
        default=attrs.Factory(
            lambda self: "monte-carlo" if self.samples else "exact", takes_self=True
        ),
        kw_only=True,
    )

    @property
    def exact(self) -> bool:
        """Whether the values are computed (to a stated accuracy), not sampled."""
        return self.method != "monte-carlo"

    @property
    def max_standard_error(self) -> float:
        """The largest standard error of any arm."""
        return max(self.standard_errors.values(), default=0.0)


@attrs.frozen
class Prediction:
    """A predicted success probability for one arm in one context, with an interval.

    ``probability`` is the posterior predictive mean ``E[expit(s)]`` for the
    log-odds ``s ~ N(logit_mean, logit_sd**2)`` (computed by quadrature, to
    about 1e-10; not MacKay's probit approximation), ``low`` and ``high`` the
    central ``level`` interval of the success probability.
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


# Beyond |s| = 40 the logistic function is 0 or 1 to within 4.3e-18.
_SATURATED: Final = 40.0


def predictive_mean(mean: float, sd: float) -> float:
    """``E[expit(s)]`` for ``s ~ N(mean, sd**2)``: the posterior predictive success probability.

    Composite Gauss-Legendre quadrature (8 nodes a panel) in standard-normal
    units, on panels at most two standard deviations and two logistic units wide, over the
    part of [-8.5, 8.5] standard deviations where ``|s| < 40``; beyond it the
    logistic function is 0 or 1 and the normal tail probability is exact.
    Accurate to about 1e-10 (tests compare it with adaptive quadrature).
    """
    from scipy import special

    if sd <= 0.0:
        return _expit(mean)
    if mean == 0.0:  # symmetric: exactly one half
        return 0.5
    low = max(-_REACH, (-_SATURATED - mean) / sd)
    high = min(_REACH, (_SATURATED - mean) / sd)
    upper = float(special.ndtr(-high)) if high < _REACH else 0.0  # P(s > 40): expit is 1
    if high <= low:
        return upper if mean > 0 else 0.0
    panels = max(1, math.ceil((high - low) / min(2.0, 2.0 / sd)))
    half = 0.5 * (high - low) / panels
    centres = low + half * (2.0 * np.arange(panels) + 1.0)
    z = centres[:, None] + half * _GL_NODES  # (panels, 8)
    weights = np.exp(-0.5 * z * z) * _GL_WEIGHTS
    inner = half * float(np.vdot(special.expit(mean + sd * z), weights)) / math.sqrt(2 * math.pi)
    return min(1.0, max(0.0, inner + upper))


def probit_approximation(mean: float, variance: float) -> float:
    """MacKay's (1992) probit approximation of ``E[expit(s)]``, ``s ~ N(mean, variance)``.

    ``expit(mean / sqrt(1 + pi variance / 8))``: cheap, and off by up to
    about 0.016 (0.0762 against 0.0677 at mean -4, sd 2); kept for
    comparison. :func:`predictive_mean` is the exact value.
    """
    return _expit(mean / math.sqrt(1.0 + math.pi * variance / 8.0))


def predict(mean: float, variance: float, level: float) -> Prediction:
    """The :class:`Prediction` of a Gaussian log-odds posterior N(mean, variance)."""
    from scipy import special

    sd = math.sqrt(variance)
    z = float(special.ndtri(0.5 + level / 2.0))
    probability = predictive_mean(mean, sd)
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


def correlated_max_propensities(
    means: FloatArray,
    covariance: FloatArray,
    *,
    relative: float = RELATIVE_ACCURACY,
    absolute: float = ABSOLUTE_ACCURACY,
) -> tuple[FloatArray, FloatArray, int]:
    """P(each of correlated normal draws N(means, covariance) is the largest), with error bounds.

    Arm ``a`` has the largest draw when every difference ``D_j - D_a`` (j !=
    a) is negative: a ``K - 1``-dimensional multivariate normal orthant
    probability. Each is computed by Genz's (1992) separation of variables
    (the differences reordered by their univariate probability, smallest
    first), which turns it into an integral over the ``K - 2``-dimensional
    unit cube of a smooth product of normal probabilities, integrated by a
    randomised rank-1 lattice rule (Richtmyer's, with the baker's periodising
    transform) under 8 fixed random shifts: deterministic, the same input
    gives the same answer. The points double (from 32 per shift, at most
    16,384) until every arm's error bound, 3.5 standard errors over the
    shifts (99 % confidence under Student's t with 7 degrees of freedom), is
    at most 0.45 of ``max(relative * value, absolute)``, so that after the
    values are normalised to sum to 1 (which moves each by at most its
    share of the others' bounds) it is at most ``max(relative * value,
    absolute)``: by default 1 % of the value down to 1e-4. With two arms the
    answer is a normal probability, exact.

    Returns
    -------
    values : ndarray
        The propensities, normalised to sum to 1.
    bounds : ndarray
        The error bound of each (its normalisation included).
    points : int
        Lattice points per arm (0 when no integration was needed).
    """
    from scipy import special

    k = means.size
    if k == 1:
        return np.ones(1), np.zeros(1), 0
    if k > MAX_GENZ_ARMS:
        raise InvalidArgumentError(
            f"exact correlated propensities take at most {MAX_GENZ_ARMS} arms, got {k}"
        )
    m = k - 1
    idx = np.arange(k)
    others = np.nonzero(idx[None, :] != idx[:, None])[1].reshape(k, m)
    diag = np.diag(covariance)
    # Covariance of the differences D_j - D_a (j != a), one (m, m) block per arm a.
    cross = covariance[others, idx[:, None]]  # cov(D_j, D_a), (K, m)
    blocks = covariance[others[:, :, None], others[:, None, :]]
    blocks = blocks - cross[:, :, None] - cross[:, None, :] + diag[:, None, None]
    limits = means[:, None] - means[others]  # D_j - D_a - its mean <= means_a - means_j
    spread = np.sqrt(np.maximum(np.diagonal(blocks, axis1=1, axis2=2), 1e-300))
    order = np.argsort(limits / spread, axis=1)
    rows = np.arange(k)[:, None]
    limits = limits[rows, order]
    blocks = blocks[rows[:, :, None], order[:, :, None], order[:, None, :]]
    try:
        factor = np.linalg.cholesky(blocks)
    except np.linalg.LinAlgError:  # not numerically positive definite: a little jitter
        jitter = 1e-12 * np.maximum(1.0, np.trace(blocks, axis1=1, axis2=2))
        factor = np.linalg.cholesky(blocks + jitter[:, None, None] * np.eye(m))
    pivots = np.diagonal(factor, axis1=1, axis2=2)
    scaled = limits / pivots  # (K, m)
    weights = factor / pivots[:, :, None]  # row i divided by its pivot
    first = special.ndtr(scaled[:, 0])
    if m == 1:
        total = float(first.sum())
        return first / total, np.abs(first / total - first), 0
    shifts = _SHIFT_TABLE[:, : m - 1]
    lattice = _LATTICE[: m - 1]
    sums = np.zeros((k, _SHIFTS))
    values, bounds = np.zeros(k), np.zeros(k)
    active = np.arange(k)  # the arms whose bound is not yet met
    done, n = 0, _FIRST_POINTS
    while True:
        j = np.arange(done + 1, n + 1, dtype=np.float64)
        w = (j[:, None] * lattice)[None, :, :] + shifts[:, None, :]
        w %= 1.0
        w = np.abs(2.0 * w - 1.0)  # (shifts, points, m - 1)
        e = np.broadcast_to(first[active, None, None], (active.size, _SHIFTS, j.size))
        f = e.copy()
        ys: list[FloatArray] = []
        for i in range(1, m):
            u = w[None, :, :, i - 1] * e
            np.maximum(u, 1e-300, out=u)
            ys.append(special.ndtri(u))
            t = np.broadcast_to(scaled[active, i][:, None, None], u.shape).copy()
            for q, y in enumerate(ys):
                t -= weights[active, i, q][:, None, None] * y
            e = special.ndtr(t)
            f *= e
        sums[active] += f.sum(axis=2)
        done = n
        estimates = sums[active] / done
        values[active] = estimates.mean(axis=1)
        bounds[active] = _BOUND * estimates.std(axis=1, ddof=1) / math.sqrt(_SHIFTS)
        # Under half the target per arm: normalising to a sum of 1 can add as much again.
        unmet = bounds[active] > 0.45 * np.maximum(relative * values[active], absolute)
        if not unmet.any() or 2 * n > _MAX_POINTS:
            break
        active = active[unmet]  # the rule is extensible: their sums carry on
        n *= 2
    total = float(values.sum())
    normalised = values / total
    # |v_a / T - p_a| <= (b_a + p_a sum_j b_j) / T, with T - 1 = sum_j (v_j - p_j).
    return normalised, (bounds + normalised * float(bounds.sum())) / total, done * _SHIFTS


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
        self._encoded: dict[Any, tuple[list[float], list[bool], bool]] = {}

    def fill(self) -> FloatArray:
        base = self.spec.default_fill
        sums = np.asarray(self.sums, dtype=np.float64)
        counts = np.asarray(self.counts, dtype=np.float64)
        return (sums + base) / (counts + 1.0)

    def row(
        self, context: Mapping[str, object] | None
    ) -> tuple[FloatArray, list[float], list[bool]]:
        """The filled design row, and the raw row and known flags (for :meth:`add`).

        Contexts of levels only (every value a string) are encoded once and
        remembered (up to 1,024 of them): a policy asked to select and then
        to update in the same context encodes it once.
        """
        key: Any = None
        if type(context) is dict:
            key = tuple(context.items())
            try:
                hit = self._encoded.get(key)
            except TypeError:  # an unhashable value: not remembered
                hit, key = None, None
            if hit is not None:
                raw, known, complete = hit
                x = np.array(raw)
                if not complete:
                    x[~np.array(known)] = self.fill()[~np.array(known)]
                return x, raw, known
        raw, known = self.spec.encode_known(context)
        complete = all(known)
        if key is not None and all(type(v) is str for v in context.values()):  # type: ignore[union-attr]
            if len(self._encoded) >= 1024:
                self._encoded.clear()
            self._encoded[key] = (raw, known, complete)
        x = np.array(raw)
        if not complete:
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
