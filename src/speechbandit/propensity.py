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
the product of the other arms' CDFs is the exponential of a sum of log-CDFs
(the fast path divides the full product by the arm's own CDF instead).

For up to 16 arms a fast path runs first.  It uses the same range and the same
quadrature, but places the panels in plain Python from a few numbers per arm:
every panel is at most ``_FAST_CURV / sqrt(-phi'')`` (taken at the panel's end
nearest 0, where ``-phi'' = (a+b) x (1-x)`` is largest), ``_FAST_SLOPE`` over the
largest ``|phi'|`` of any arm on that arm's range, and ``_FAST_POLE`` times the
distance to the logistic function's poles.  The quadrature then takes about
twenty numpy calls.  Its answer is checked a posteriori (every CDF must come to
1 at the right end, the propensities must sum to 1, the left cut must lie in an
arm's ``1e-9`` tail); a state needing more than ``_FAST_MAX_PANELS`` panels (very
skewed arms) is tried on a piecewise grid (the slope limit taken piece by piece,
see ``_piecewise_edges``), and a state failing a check takes the careful path above.

Parameters are accepted in ``[MIN_PARAMETER, MAX_PARAMETER]`` = [1e-3, 1e9]. Near
1e-3 the mass lies beyond what a double can tell from 0 or 1 (logits of +-4e4):
everything is computed in the logit variable, with the leading term of the
series ``I_x(a, b) = x^a / (a B(a, b)) (1 + O(b x))`` for quantiles and CDFs
past ``x = 1e-280``. More than 16 arms are pruned first (an arm that cannot
reach the range where the maximum lies gets 0; see :func:`thompson_propensities`),
then put on the fast or piecewise grid whose panels are halved until the
checks pass: time and memory grow as arms kept x nodes.
"""

from __future__ import annotations

import math
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from numpy.polynomial import legendre as _legendre

from .errors import InvalidArgumentError

__all__ = ["MAX_EXACT_ARMS", "MAX_PARAMETER", "MIN_PARAMETER", "thompson_propensities"]

#: The smallest Beta parameter accepted (and the floor forgetting shrinks to).
MIN_PARAMETER: Final = 1e-3
#: The largest Beta parameter accepted.
MAX_PARAMETER: Final = 1e9
#: The most arms the exact quadrature takes. Its time and memory grow as arms kept x
#: nodes, and past about a thousand arms the node count grows too (3,000 equal arms
#: took minutes and gigabytes); ``method="monte-carlo"`` takes any number of arms.
MAX_EXACT_ARMS: Final = 1024
# Monte Carlo propensities draw in batches of at most this many values (memory bound).
_MC_BATCH_VALUES = 4_000_000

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
# Every arm's 1e-11 tail quantiles lie within this, in logit space, for
# parameters in [MIN_PARAMETER, MAX_PARAMETER] (about 4e4 at 1e-3).
_S_LIMIT = 1e6
# Below this logit, x = expit(s) is too close to 0 for betainc and
# betaincinv (it underflows past -745): the CDF and the quantile come from
# the leading term of the series, I_x(a, b) = x^a / (a B(a, b)) (1 + O(b x)),
# whose relative error there is below 1e-270.
_S_ASYMPTOTIC = -650.0
# Arms beyond this many go through pruning first (see thompson_propensities),
# at this tail probability.
_PRUNE_FROM = 16
_PRUNE_TAIL = 1e-15
# The fast grid's panel limit when the usual one is not enough (skewed or many arms).
_WIDE_PANELS = 2048
_MAX_REFINED_PANELS = 8192


def _validate(alpha: npt.ArrayLike, beta: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return ``concatenate([alpha, beta])`` as float64 after checking the inputs."""
    # Fast acceptance of the usual input (two equal-length 1-D sequences of
    # positive finite numbers) in one conversion; anything else is diagnosed below.
    try:
        pair = np.array((alpha, beta), dtype=np.float64)
    except (TypeError, ValueError):
        pair = None
    if pair is not None and pair.ndim == 2 and pair.shape[1] > 0:
        both = pair.reshape(-1)
        values = both.tolist()
        # NaN fails every comparison, so it can slip past min/max only when it
        # is not first, and then the sum is NaN.
        if (
            MIN_PARAMETER <= min(values)
            and max(values) <= MAX_PARAMETER
            and sum(values) == sum(values)
        ):
            return both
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
    for name, arr in (("alpha", a), ("beta", b)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite, got {arr.tolist()}")
        if not np.all(arr > 0):
            raise ValueError(f"{name} must be > 0, got {arr.tolist()}")
        if not np.all((arr >= MIN_PARAMETER) & (arr <= MAX_PARAMETER)):
            raise InvalidArgumentError(
                f"{name} must lie in [{MIN_PARAMETER:g}, {MAX_PARAMETER:g}], the range in which "
                f"the propensities are exact, got {arr.tolist()}"
            )
    return np.concatenate((a, b))


_SCIPY_SPECIAL: Any = None


def _special() -> Any:
    """scipy.special, imported on first use (``import speechbandit`` stays light)."""
    global _SCIPY_SPECIAL
    if _SCIPY_SPECIAL is None:
        from scipy import special

        _SCIPY_SPECIAL = special
    return _SCIPY_SPECIAL


def _logit_quantiles(both: npt.NDArray[np.float64], k: int, tail: float) -> npt.NDArray[np.float64]:
    """Logits of each arm's lower ``tail`` quantile, then minus those of the upper ones.

    Both tails are lower quantiles (``x = I^-1(a, b; tail)`` and ``1 - x =
    I^-1(b, a; tail)``) so that values next to 1 keep full precision; a
    quantile too close to 0 for ``betaincinv`` comes from the series'
    leading term, ``log x = (log tail + log a + log B(a, b)) / a``.
    """
    special = _special()
    swapped = np.concatenate((both[k:], both[:k]))
    q = special.betaincinv(both, swapped, tail)
    out: npt.NDArray[np.float64] = special.logit(q)  # -inf at 0, no warning
    if min(q.tolist()) < 1e-280:
        tiny = q < 1e-280
        p, o = both[tiny], swapped[tiny]
        out[tiny] = (math.log(tail) + np.log(p) + special.betaln(p, o)) / p
    return out


def _cdf_at(
    a: npt.NDArray[np.float64], b: npt.NDArray[np.float64], s: float
) -> npt.NDArray[np.float64]:
    """Every arm's CDF at logit ``s`` (complemented on the right for precision)."""
    special = _special()
    result: npt.NDArray[np.float64]
    if s <= 0.0:
        if s > _S_ASYMPTOTIC:
            inside: npt.NDArray[np.float64] = special.betainc(a, b, _expit(s))
            return inside
        log_beta: npt.NDArray[np.float64] = special.betaln(a, b)
        result = np.exp(a * s - np.log(a) - log_beta)
    elif s < -_S_ASYMPTOTIC:
        complement: npt.NDArray[np.float64] = 1.0 - special.betainc(b, a, _expit(-s))
        return complement
    else:
        log_beta = special.betaln(a, b)
        result = 1.0 - np.exp(-b * s - np.log(b) - log_beta)
    np.minimum(result, 1.0, out=result)
    np.maximum(result, 0.0, out=result)
    return result


def _expit(s: float) -> float:
    """1 / (1 + e^-s) without overflow."""
    if s >= 0.0:
        return 1.0 / (1.0 + math.exp(-s))
    e = math.exp(s)
    return e / (1.0 + e)


# --------------------------------------------------------------------------- fast path
#
# For a handful of arms (the usual case) the panels are placed in plain Python
# from a few per-arm numbers, and the quadrature runs in about twenty numpy
# calls.  Rule: every panel is at most
#   _FAST_CURV / sqrt(-phi_b'')   for every arm b whose range holds the panel, at
#                                 the panel's end nearest 0 (-phi'' = (a+b) x (1-x)
#                                 decreases away from 0),
#   _FAST_SLOPE / max |phi_b'|    for every arm b whose range holds the panel
#                                 (maximum over the arm's range [s_lo, hi_b]),
#   _FAST_POLE * max(|s|, pi)     at the panel's end nearest 0 (pole distance).
# States needing more than _FAST_MAX_PANELS panels (very skewed arms), and any
# result failing the a-posteriori checks, take the careful path instead.
_FAST_MAX_ARMS = 16
_FAST_MAX_PANELS = 64
_FAST_CURV = 2.0
_FAST_SLOPE = 12.0
_FAST_POLE = 1.0
# A-posteriori checks: every arm's CDF must integrate to 1 over the range, and
# the propensities (an independent sum over the same grid) must add up to 1.
_FAST_CDF_CHECK = 1e-9
_FAST_SUM_CHECK = 1e-8


def _edge_matrices(max_panels: int) -> npt.NDArray[np.float64]:
    """``m @ edges`` gives minus the nodes and each node's panel half-width."""
    u = 0.5 * _NODES1
    m = np.zeros((2, _ORDER * max_panels, max_panels + 1))
    for i in range(max_panels):
        rows = slice(_ORDER * i, _ORDER * (i + 1))
        m[0, rows, i] = u - 1.0
        m[0, rows, i + 1] = -u
        m[1, rows, i] = -0.5
        m[1, rows, i + 1] = 0.5
    return m


_EDGE_TO_NODES = _edge_matrices(_FAST_MAX_PANELS)
_EDGE_TO_NODES.setflags(write=False)
_WEIGHTS_TILED = np.tile(_WEIGHTS, _FAST_MAX_PANELS)
_WEIGHTS_TILED.setflags(write=False)
_ONES = np.ones(_FAST_MAX_ARMS)
_ONES.setflags(write=False)
_PI = math.pi


def _outward(r0: float, r1: float, width: float, curv: float, out: list[float]) -> None:
    """Append panel ends on ``[r0, r1]`` (``0 <= r0``, distances from 0), after ``r0``.

    The width limit at distance ``r`` is ``min(width, _FAST_POLE * max(r, pi),
    curv * cosh(r / 2))``, non-decreasing in ``r``, so a panel that takes the
    limit at its inner end satisfies it everywhere.
    """
    r = r0
    start = len(out)
    cosh = math.cosh
    while True:
        w = _FAST_POLE * (r if r > _PI else _PI)
        c = curv * cosh(0.5 * r if r < 1400.0 else 700.0)  # no overflow
        if c < w:
            w = c
        if w >= width:
            n = math.ceil((r1 - r) / width - 1e-9)
            if n > 1:
                step = (r1 - r) / n
                out.extend([r + step * i for i in range(1, n)])
            out.append(r1)
            return
        r += w
        if r >= r1:
            # Overshot: shrink every step by the same factor to land on r1.
            scale = (r1 - r0) / (r - r0)
            out[start:] = [r0 + (p - r0) * scale for p in out[start:]]
            out.append(r1)
            return
        out.append(r)


def _fast_edges(
    logits: list[float], params: list[float], k: int, max_panels: int = _FAST_MAX_PANELS
) -> list[float]:
    """Panel edges for the fast path (empty when degenerate or too many panels).

    ``logits`` holds the logits of the lower ``_TAIL`` quantiles, then those of
    the complements of the upper ones; ``params`` holds alpha, then beta.
    """
    s_lo = max(logits[:k])
    if not s_lo < _S_LIMIT:
        return []
    if s_lo < -_S_LIMIT:
        s_lo = -_S_LIMIT
    x_lo = _expit(s_lo)
    # Per arm whose range [s_lo, hi] is not empty: (hi, max |phi'| on it, a + b).
    arms = []
    for i in range(k):
        u = -logits[k + i]
        if u > s_lo:
            if u > _S_LIMIT:
                u = _S_LIMIT
            a = params[i]
            n = a + params[k + i]
            slope = abs(a - n * x_lo)
            other = abs(a - n * _expit(u))
            arms.append((u, other if other > slope else slope, n))
    if not arms:
        return []
    arms.sort(reverse=True)
    # Segments with constant (max slope, max a + b) over the arms whose range
    # holds them: right to left the arms only accumulate, and a cut is made
    # only where an arm tightens a limit.
    # A piece shorter than one panel of the tighter limits on its left is merged
    # into that neighbour (which is always conservative).
    right, slope, n_max = arms[0]
    segments = []
    for u, arm_slope, n in arms[1:]:
        if arm_slope > slope or n > n_max:
            tighter = arm_slope if arm_slope > slope else slope
            if (right - u) * tighter > _FAST_SLOPE:
                segments.append((u, right, slope, n_max))
                right = u
            slope = tighter
            if n > n_max:
                n_max = n
    segments.append((s_lo, right, slope, n_max))
    segments.reverse()
    return _emit(segments, s_lo, max_panels)


# Where the piecewise grid cuts the range besides the arms' range ends: each
# arm's log-density slope phi'(s) = a - (a + b) expit(s) changes from a to -b
# across |s| < 8 and hardly at all outside.
_CUTS = (-8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0)


def _piecewise_edges(
    logits: list[float], params: list[float], k: int, max_panels: int = _FAST_MAX_PANELS
) -> list[float]:
    """Panel edges with the slope limit taken piece by piece (empty when too many).

    The fast grid bounds each arm's slope by its maximum over the arm's whole
    range, which is far too tight for a skewed arm (a = 27, b = 0.05 has slope
    27 at its left end and 0.05 over the hundreds of logits to its right).
    Here the range is cut at ``_CUTS`` (and, for a few arms, where each arm's
    range ends), and on each piece the slope of every arm whose range
    overlaps it is bounded by its values at the piece's two ends (phi' is
    monotone, so |phi'| is largest at an end).
    """
    s_lo = max(logits[:k])
    if not -_S_LIMIT < s_lo < _S_LIMIT:
        return []
    arms = []
    for i in range(k):
        u = min(-logits[k + i], _S_LIMIT)
        if u > s_lo:
            arms.append((u, params[i], params[i] + params[k + i]))
    if not arms:
        return []
    top = max(u for u, _, _ in arms)
    points = [s_lo, *(c for c in _CUTS if s_lo < c < top), top]
    if len(arms) > _FAST_MAX_ARMS:
        return _emit(_pieces_many(arms, points), s_lo, max_panels)
    # A few arms: also cut where an arm's range ends (it stops constraining there).
    points = sorted({*points, *(u for u, _, _ in arms)})
    segments = []
    for left, right in zip(points[:-1], points[1:], strict=True):
        x_left, x_right = _expit(left), _expit(right)
        slope = n_max = 0.0
        for u, a, n in arms:
            if u > left:  # the arm's range overlaps the piece
                slope = max(slope, abs(a - n * x_left), abs(a - n * x_right))
                n_max = max(n_max, n)
        segments.append((left, right, slope, n_max))
    return _emit(segments, s_lo, max_panels)


def _pieces_many(
    arms: list[tuple[float, float, float]], points: list[float]
) -> list[tuple[float, float, float, float]]:
    """:func:`_piecewise_edges`' pieces for many arms, as one (arms x points) array."""
    u, a, n = (np.array(column) for column in zip(*arms, strict=True))
    at = np.array(points)
    x = 0.5 * (1.0 + np.tanh(0.5 * at))  # expit, without overflow
    slope = np.abs(a[:, None] - n[:, None] * x[None, :])
    active = u[:, None] > at[None, :-1]
    ends = np.maximum(slope[:, :-1], slope[:, 1:])
    piece_slope = np.where(active, ends, 0.0).max(axis=0)
    piece_n = np.where(active, n[:, None], 0.0).max(axis=0)
    return list(zip(points[:-1], points[1:], piece_slope.tolist(), piece_n.tolist(), strict=True))


def _emit(
    segments: list[tuple[float, float, float, float]], s_lo: float, max_panels: int
) -> list[float]:
    """Panel edges over ``segments`` (left to right: left, right, max slope, max a + b)."""
    edges = [s_lo]
    limit = max_panels + 1
    pole = _FAST_POLE * _PI
    for left, right, slope, n_max in segments:
        width = _FAST_SLOPE / slope if slope > 0.0 else math.inf
        curv = 2.0 * _FAST_CURV / math.sqrt(n_max)
        inner = 0.0 if left < 0.0 < right else (-right if right <= 0.0 else left)
        inner_pole = pole if inner < _PI else _FAST_POLE * inner
        if width <= inner_pole and width <= curv * math.cosh(min(0.5 * inner, 700.0)):
            # The width limit binds everywhere (the others are smallest at the
            # segment's point nearest 0).
            count = max(1, math.ceil((right - left) / width - 1e-9))
            if len(edges) + count > limit:
                return []
            step = (right - left) / count
            edges.extend([left + step * i for i in range(1, count)])
            edges.append(right)
        elif left < 0.0:
            mirrored: list[float] = []
            _outward(-right if right < 0.0 else 0.0, -left, width, curv, mirrored)
            edges.extend([-r for r in mirrored[-2::-1]])
            if right > 0.0:
                edges.append(0.0)
                _outward(0.0, right, width, curv, edges)
            else:
                edges.append(right)
        else:
            _outward(left, right, width, curv, edges)
        if len(edges) > limit:
            return []
    return edges


def _fast(
    both: npt.NDArray[np.float64], k: int, max_panels: int = _FAST_MAX_PANELS
) -> npt.NDArray[np.float64] | None:
    """Propensities on a cheaply placed grid, or None when the careful path is needed."""
    logits = _logit_quantiles(both, k, _TAIL).tolist()
    params = both.tolist()
    edges = _fast_edges(logits, params, k, max_panels)
    if not edges:  # skewed arms: the slope limit piece by piece
        edges = _piecewise_edges(logits, params, k, max_panels)
        if not edges:
            return None
    return _quadrature(both, k, edges)


def _refined(both: npt.NDArray[np.float64], k: int) -> npt.NDArray[np.float64] | None:
    """Many arms: the fast grid, every panel halved until the checks pass.

    The per-arm limits do not see how steeply the product of hundreds of
    CDFs rises where the maximum lies; the checks do (the propensities are
    the increments of that product, so they sum to 1 only when it is
    resolved), and halving every panel resolves it.
    """
    logits = _logit_quantiles(both, k, _TAIL).tolist()
    params = both.tolist()
    edges = _fast_edges(logits, params, k, _WIDE_PANELS)
    piecewise = _piecewise_edges(logits, params, k, _WIDE_PANELS)
    if piecewise and (not edges or len(piecewise) < len(edges)):
        edges = piecewise
    while edges and len(edges) <= _MAX_REFINED_PANELS:
        result = _quadrature(both, k, edges)
        if result is not None:
            return result
        ends = np.array(edges)
        middle = 0.5 * (ends[1:] + ends[:-1])
        edges = np.stack((ends[:-1], middle), axis=1).ravel().tolist() + [edges[-1]]
    return None


def _quadrature(
    both: npt.NDArray[np.float64], k: int, edges: list[float]
) -> npt.NDArray[np.float64] | None:
    """The fast path's quadrature on panels ``edges``; None if a check fails."""
    special = _special()
    a = both[:k]
    b = both[k:]
    s_lo = edges[0]
    n_panels = len(edges) - 1
    n = _ORDER * n_panels
    # Log-densities times the panel half-widths as one matmul over a basis of
    # log x = -log(1 + e^-s), -s, log(half-width) and -1:
    # phi + log(half) = (a + b) log x + b (-s) + log(half) - log B(a, b).
    basis = np.empty((4, n))
    if n_panels <= _FAST_MAX_PANELS:
        np.matmul(_EDGE_TO_NODES[:, :n, : n_panels + 1], np.array(edges), out=basis[1:3])
        weights = _WEIGHTS_TILED[:n]
        ones = _ONES[:k] if k <= _FAST_MAX_ARMS else np.ones(k)
    else:
        ends = np.array(edges)
        half = 0.5 * (ends[1:] - ends[:-1])
        np.negative((ends[:-1, None] + half[:, None] * _NODES1).ravel(), out=basis[1])
        basis[2] = np.repeat(half, _ORDER)
        weights = np.tile(_WEIGHTS, n_panels)
        ones = np.ones(k)
    log_x = basis[0]
    if s_lo > -700.0:  # e^-s cannot overflow: the cheaper form
        np.exp(basis[1], out=log_x)
        np.log1p(log_x, out=log_x)
    else:
        np.logaddexp(0.0, basis[1], out=log_x)
    np.negative(log_x, out=log_x)
    np.log(basis[2], out=basis[2])
    basis[3] = -1.0
    coef = np.concatenate((a + b, b, ones, special.betaln(a, b)))
    pdf = coef.reshape(4, k).T @ basis
    many = k > _FAST_MAX_ARMS
    if many:
        # Many arms: keep every number normal (subnormal arithmetic is ~100x
        # slower). A density below e^-300 counts as e^-300 (CDFs move by less
        # than 1e-120), a CDF below 1e-30 as 1e-30 and a product of CDFs below
        # 1e-150 as 1e-150: each propensity moves by less than K * 1e-30.
        np.maximum(pdf, -300.0, out=pdf)
    np.exp(pdf, out=pdf)

    # CDFs: exact value at s_lo, then cumulative integration panel by panel.
    cdf0 = _cdf_at(a, b, s_lo)
    by_panel = pdf.reshape(k * n_panels, _ORDER)
    before = np.empty((k, n_panels + 1))
    before[:, 0] = cdf0
    before[:, 1:] = (by_panel @ _WEIGHTS).reshape(k, n_panels)
    np.add.accumulate(before, axis=1, out=before)
    # (A B^T)^T for many arms: a tall, skinny product is ~10x slower in threaded BLAS.
    cum = (_CUM_T.T @ by_panel.T).T if many else by_panel @ _CUM_T
    cdf_by_panel = cum.reshape(k, n_panels, _ORDER)
    cdf_by_panel += before[:, :-1, None]
    cdf = cdf_by_panel.reshape(k, n)
    # sum_n f_a w_n prod_{b != a} F_b = (f h / F) @ (W prod_b F_b); every F >= 1e-300.
    if many:
        np.maximum(cdf, 1e-30, out=cdf)
        others = np.multiply.reduce(cdf[:4], axis=0)
        for start in range(4, k, 4):
            others *= np.multiply.reduce(cdf[start : start + 4], axis=0)
            np.maximum(others, 1e-150, out=others)
    else:
        np.maximum(cdf, 1e-300, out=cdf)
        others = np.multiply.reduce(cdf, axis=0)
    others *= weights
    pdf /= cdf
    result: npt.NDArray[np.float64] = pdf @ others
    values = result.tolist()
    total = math.fsum(values)
    ends = before[:, -1].tolist()
    # Left truncation error <= prod_b F_b(s_lo) <= min(cdf0): checked here too.
    # Written so that NaN fails them.
    if not (
        abs(total - 1.0) <= _FAST_SUM_CHECK
        and 1.0 - _FAST_CDF_CHECK <= min(ends)
        and max(ends) <= 1.0 + _FAST_CDF_CHECK
        and min(cdf0.tolist()) <= _FAST_CDF_CHECK
    ):
        return None
    result /= total
    return result


def thompson_propensities(
    alpha: npt.ArrayLike,
    beta: npt.ArrayLike,
    *,
    method: str = "exact",
    draws: int = 100_000,
    seed: int | np.random.Generator | None = None,
) -> npt.NDArray[np.float64]:
    """Probability that each arm has the largest draw under Thompson sampling.

    For independent ``theta_a ~ Beta(alpha_a, beta_a)``, computes
    ``P(theta_a > theta_b for all b != a)`` for every arm ``a`` by composite
    Gauss-Legendre quadrature of ``f_a(x) * prod_{b != a} F_b(x)`` in the logit
    variable.  The absolute error is below ``1e-6`` per arm (typically about
    ``1e-10`` or better); parameters must lie in ``[MIN_PARAMETER,
    MAX_PARAMETER]`` = [1e-3, 1e9].  With more than 16 arms, an arm whose
    upper 1e-15 quantile is below the largest lower 1e-11 quantile gets 0 (its
    true share is below 1e-15 + 1e-11).

    The exact quadrature takes at most :data:`MAX_EXACT_ARMS` (1,024) arms;
    ``method="monte-carlo"`` estimates the shares of any number of arms from
    ``draws`` joint draws instead (an approximation, chosen by the caller: each
    share's standard error is ``sqrt(p (1 - p) / draws)``).

    Parameters
    ----------
    alpha, beta : array_like
        1-D arrays of equal length ``K >= 1`` with the Beta parameters of each
        arm; every entry must be finite and ``> 0``.  Fractional values are fine.
    method : {"exact", "monte-carlo"}
        ``"exact"`` (the default): quadrature, at most :data:`MAX_EXACT_ARMS` arms.
        ``"monte-carlo"``: the share of ``draws`` joint Thompson draws each arm wins.
    draws : int
        The number of joint draws for ``method="monte-carlo"`` (at least 1).
    seed : int, numpy.random.Generator or None
        The random stream of ``method="monte-carlo"`` (``None``: fresh entropy).

    Returns
    -------
    numpy.ndarray
        Float64 array of shape ``(K,)``: non-negative, summing to 1 (tiny
        quadrature drift is renormalised).  ``K == 1`` gives ``[1.0]``.

    Raises
    ------
    ValueError
        If the inputs are not 1-D, differ in shape, are empty, or contain
        non-finite or non-positive values; an
        :class:`~speechbandit.errors.InvalidArgumentError` (a ``ValueError``)
        for values outside [1e-3, 1e9].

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
    >>> shares = thompson_propensities([2, 1], [1, 1], method="monte-carlo", seed=1)
    >>> print(np.round(shares, 2))
    [0.67 0.33]
    """
    if method not in ("exact", "monte-carlo"):
        raise InvalidArgumentError(f"method must be 'exact' or 'monte-carlo', got {method!r}")
    both = _validate(alpha, beta)
    k = both.size // 2
    if method == "monte-carlo":
        return _monte_carlo(both, k, draws, seed)
    if k > MAX_EXACT_ARMS:
        raise InvalidArgumentError(
            f"exact propensities take at most {MAX_EXACT_ARMS} arms, got {k}: their cost "
            "grows faster than the arms past that; pass method='monte-carlo' (and draws=, "
            "seed=) for an estimate"
        )
    if k == 1:
        return np.ones(1)
    if k <= _PRUNE_FROM:
        return _propensities(both, k)
    # Many arms: most have no mass where the maximum lies. An arm whose upper
    # _PRUNE_TAIL quantile is below the largest lower _TAIL quantile s_lo (the
    # range's left end) is the largest only if it exceeds s_lo (probability
    # <= _PRUNE_TAIL) or if every arm is below s_lo (<= _TAIL, the truncation
    # already made): it gets 0, an absolute error below 1e-15 + 1e-11.
    lower = _logit_quantiles(both, k, _TAIL)[:k]
    upper = -_logit_quantiles(both, k, _PRUNE_TAIL)[k:]
    kept = np.flatnonzero(upper >= lower.max())
    result = np.zeros(k)
    if kept.size == 1:
        result[kept] = 1.0
    else:
        result[kept] = _propensities(np.concatenate((both[:k][kept], both[k:][kept])), kept.size)
    return result


def _monte_carlo(
    both: npt.NDArray[np.float64], k: int, draws: object, seed: object
) -> npt.NDArray[np.float64]:
    """The share of ``draws`` joint Beta draws that each arm wins, drawn in bounded batches."""
    if isinstance(draws, bool) or not isinstance(draws, int | np.integer) or draws < 1:
        raise InvalidArgumentError(f"draws must be a whole number >= 1, got {draws!r}")
    if seed is not None and not isinstance(seed, np.random.Generator):
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InvalidArgumentError(
                f"seed must be a non-negative integer, a numpy Generator or None, got {seed!r}"
            )
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    a, b = both[:k], both[k:]
    wins = np.zeros(k, dtype=np.int64)
    batch = max(1, _MC_BATCH_VALUES // k)
    left = int(draws)
    while left > 0:
        n = min(batch, left)
        winners = np.argmax(rng.beta(a, b, size=(n, k)), axis=1)
        wins += np.bincount(winners, minlength=k)
        left -= n
    shares: npt.NDArray[np.float64] = wins / float(draws)
    return shares


def _propensities(both: npt.NDArray[np.float64], k: int) -> npt.NDArray[np.float64]:
    """The fast grid (refined for many arms), else the careful path."""
    result = _fast(both, k) if k <= _FAST_MAX_ARMS else _refined(both, k)
    if result is not None:
        return result
    return _careful(both, k)


def _careful(both: npt.NDArray[np.float64], k: int) -> npt.NDArray[np.float64]:
    """The general path: panels from the resolution coordinate on a candidate grid."""
    special = _special()
    a = both[:k]
    b = both[k:]

    # Range where the maximum can lie, from per-arm tail quantiles in logit space.
    q_logit = np.maximum(_logit_quantiles(both, k, _TAIL), -_S_LIMIT)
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
    with np.errstate(over="ignore"):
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
    cdf0 = _cdf_at(a, b, s_lo)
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
