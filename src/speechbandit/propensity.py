"""Exact Thompson-sampling propensities for independent Beta-Bernoulli arms.

The probability that arm ``a`` has the largest of independent draws
``theta_b ~ Beta(alpha_b, beta_b)`` is

    P(a) = integral_0^1 f_a(x) * prod_{b != a} F_b(x) dx.

The integral is evaluated in the logit variable ``s = log(x / (1 - x))``, where
every Beta density becomes a smooth, log-concave function with exponential
tails (no endpoint singularities, and no loss of resolution next to 0 or 1).
The integration range is the interval where the maximum can lie (above every
arm's lower ``1e-11`` quantile, below the largest upper quantile).  That range is
cut into composite Gauss-Legendre panels whose widths follow the local scale of
the densities: for each arm, a "resolution coordinate" combining curvature
(``sqrt(-phi'')``) and log-density slope (``|phi'|``) is known in closed form,
and panels are placed uniformly in the pointwise maximum over arms.  All arms
share one node grid; the CDFs on that grid come from one ``betainc`` call per
arm at the left end plus spectral cumulative integration of the densities, and
the product of the other arms' CDFs uses prefix/suffix products.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numpy.polynomial import legendre as _legendre
from scipy import special

__all__ = ["thompson_propensities"]

# Gauss-Legendre order per panel, and its cumulative-integration matrix:
# _CUM[i, j] = integral_{-1}^{t_i} l_j(t) dt for the Lagrange basis l_j at the nodes.
_ORDER = 8
_NODES, _WEIGHTS = _legendre.leggauss(_ORDER)
_NODES.setflags(write=False)
_NODES1 = _NODES + 1.0
_NODES1.setflags(write=False)
_WEIGHTS.setflags(write=False)


def _cumulative_matrix(nodes: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    n = nodes.size
    vander = _legendre.legvander(nodes, n - 1)
    integrated = np.empty((n, n))
    for k in range(n):
        unit = np.zeros(n)
        unit[k] = 1.0
        integrated[:, k] = _legendre.legval(nodes, _legendre.legint(unit, lbnd=-1.0))
    result = np.linalg.solve(vander.T, integrated.T).T
    return np.asarray(result, dtype=np.float64)


_CUM_T = _cumulative_matrix(_NODES).T.copy()
_CUM_T.setflags(write=False)

# Tail probability left out on each side of each arm when choosing the range.
_TAIL = 1e-11
# Panel budget: one panel per _CURV local standard deviations and per _SLOPE
# e-folds of any arm's density (whichever is finer).
_CURV = 2.5
_SLOPE = 6.0
_POLE = 1.0
# Candidate points (in units of an arm's standard deviation in logit space)
# used to locate where each arm dominates the resolution requirement.
_TEMPLATE = np.array([0.0, 1.0, 2.0, 3.0, 4.5, 7.0, 12.0, 20.0, 35.0, 60.0, 100.0])
_TEMPLATE = np.concatenate([-_TEMPLATE[:0:-1], _TEMPLATE])
_TEMPLATE.setflags(write=False)
# logit(x) never needs to go beyond the smallest normal double.
_S_LIMIT = 700.0


def _validate(alpha: npt.ArrayLike, beta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return ``concatenate([alpha, beta])`` as float64 after checking the inputs."""
    try:
        a = np.asarray(alpha, dtype=np.float64)
        b = np.asarray(beta, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"alpha and beta must be arrays of real numbers: {exc}") from exc
    if a.ndim != 1 or b.ndim != 1:
        raise ValueError(f"alpha and beta must be 1-D arrays, got shapes {a.shape} and {b.shape}")
    if a.shape != b.shape:
        raise ValueError(f"alpha and beta must have the same shape, got {a.shape} and {b.shape}")
    if a.size == 0:
        raise ValueError("alpha and beta must contain at least one arm, got empty arrays")
    both = np.concatenate((a, b))
    if not all(0.0 < v < np.inf for v in both.tolist()):
        for name, values in (("alpha", a), ("beta", b)):
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{name} must be finite, got {values.tolist()}")
            if not np.all(values > 0):
                raise ValueError(f"{name} must be > 0, got {values.tolist()}")
    return both


def thompson_propensities(alpha: npt.ArrayLike, beta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Probability that each arm has the largest draw under Thompson sampling.

    For independent ``theta_a ~ Beta(alpha_a, beta_a)``, computes
    ``P(theta_a > theta_b for all b != a)`` for every arm ``a`` by composite
    Gauss-Legendre quadrature of ``f_a(x) * prod_{b != a} F_b(x)`` in the logit
    variable.  The absolute error is below ``1e-6`` per arm (typically about
    ``1e-10`` or better) for parameters in ``[0.05, 5000]`` and up to 64 arms.

    Parameters
    ----------
    alpha, beta : array_like
        1-D arrays of equal length ``K >= 1`` with the Beta parameters of each
        arm; every entry must be finite and ``> 0``.  Fractional values are fine.

    Returns
    -------
    numpy.ndarray
        Float64 array of shape ``(K,)``: non-negative, summing to 1 (tiny
        quadrature drift is renormalised).  ``K == 1`` gives ``[1.0]``.

    Raises
    ------
    ValueError
        If the inputs are not 1-D, differ in shape, are empty, or contain
        non-finite or non-positive values.

    Notes
    -----
    Ties have probability zero for continuous draws, so the result is the
    exact sampling distribution of the arm a Thompson sampler picks.  Identical
    arms receive equal shares up to floating-point rounding (about 1e-16).

    Examples
    --------
    >>> import numpy as np
    >>> print(np.round(thompson_propensities([1.0, 1.0], [1.0, 1.0]), 6))
    [0.5 0.5]
    >>> print(np.round(thompson_propensities([2, 1], [1, 1]), 6))
    [0.666667 0.333333]
    """
    both = _validate(alpha, beta)
    k = both.size // 2
    if k == 1:
        return np.ones(1)
    a = both[:k]
    b = both[k:]

    # Range where the maximum can lie, from per-arm tail quantiles in logit space.
    # Both tails are obtained as lower quantiles so that values next to 1 keep
    # full precision: x = I^-1(a, b; eps) and 1 - x = I^-1(b, a; eps).
    q_logit = special.logit(special.betaincinv(both, both.reshape(2, k)[::-1].ravel(), _TAIL))
    q_logit = np.maximum(q_logit, -_S_LIMIT)
    lo = q_logit[:k]
    hi = -q_logit[k:]
    s_lo = float(lo.max())
    s_hi = float(hi.max())

    # Candidate points: each arm's mode and standard-deviation template (logit
    # space), and each arm's own range ends, clipped to the global range.
    mode = np.log(a / b)
    sd = np.sqrt(1.0 / a + 1.0 / b)
    cand = np.concatenate(((mode[:, None] + sd[:, None] * _TEMPLATE).ravel(), q_logit, -q_logit))
    np.minimum(cand, s_hi, out=cand)
    np.maximum(cand, s_lo, out=cand)
    cand.sort()

    # Closed-form resolution coordinate per arm on each candidate interval:
    # curvature part  sqrt(a+b) * 2*atan(exp(s/2)) / _CURV  (integral of sqrt(-phi''))
    # slope part      |phi(s1) - phi(s0)| / _SLOPE          (phi monotone between modes)
    # An arm only asks for resolution inside its own range [lo, hi].
    log_x = -np.logaddexp(0.0, -cand)
    phi = (a * (1.0 / _SLOPE))[:, None] * log_x + (b * (1.0 / _SLOPE))[:, None] * (log_x - cand)
    curv = np.arctan(np.exp(0.5 * cand))
    dz = (np.sqrt(a + b) * (2.0 / _CURV))[:, None] * (curv[1:] - curv[:-1])
    dz += np.abs(phi[:, 1:] - phi[:, :-1])
    inside = (cand[:-1] >= lo[:, None]) & (cand[1:] <= hi[:, None])
    dz *= inside
    # The integrand's only singularities are at s = +-i*pi*(2j+1) (poles of the
    # logistic function); keep panels shorter than _POLE times their distance.
    pole = np.arcsinh(cand * (1.0 / np.pi))
    zcum = np.empty(cand.size)
    zcum[0] = 0.0
    np.cumsum(dz.max(axis=0) + (pole[1:] - pole[:-1]) * (1.0 / _POLE), out=zcum[1:])
    n_panels = max(1, int(np.ceil(zcum[-1])))
    edges = np.interp(np.arange(n_panels + 1) * (zcum[-1] / n_panels), zcum, cand)

    half = 0.5 * (edges[1:] - edges[:-1])
    nodes = (edges[:-1, None] + half[:, None] * _NODES1).ravel()
    weights = (half[:, None] * _WEIGHTS).ravel()

    # Densities in logit space: f(s) = x^a (1-x)^b / B(a, b).
    log_x = -np.logaddexp(0.0, -nodes)
    pdf = np.exp(a[:, None] * log_x + b[:, None] * (log_x - nodes) - special.betaln(a, b)[:, None])

    # CDFs on the grid: exact value at the left end (complemented on the right
    # half for precision) plus cumulative spectral integration of the density.
    if s_lo <= 0.0:
        cdf0 = special.betainc(a, b, special.expit(s_lo))
    else:
        cdf0 = 1.0 - special.betainc(b, a, special.expit(-s_lo))
    pdf_p = pdf.reshape(k * n_panels, _ORDER)
    totals = (pdf_p @ _WEIGHTS).reshape(k, n_panels) * half
    before = np.cumsum(totals, axis=1)
    before -= totals
    before += cdf0[:, None]
    cdf = (pdf_p @ _CUM_T).reshape(k, n_panels, _ORDER)
    cdf *= half[:, None]
    cdf += before[:, :, None]
    cdf = cdf.reshape(k, -1)
    np.minimum(cdf, 1.0, out=cdf)
    np.maximum(cdf, 1e-300, out=cdf)

    # Product of the other arms' CDFs as exp(sum of log-CDFs minus the arm's own):
    # no division, and clipping at 1e-300 is harmless because the arm's own term
    # cancels exactly while any other clipped arm makes the product negligible.
    log_cdf = np.log(cdf)
    log_cdf -= log_cdf.sum(axis=0)
    np.negative(log_cdf, out=log_cdf)
    pdf *= np.exp(log_cdf, out=log_cdf)
    result: npt.NDArray[np.float64] = np.asarray(pdf @ weights, dtype=np.float64)
    np.maximum(result, 0.0, out=result)
    result /= result.sum()
    return result
