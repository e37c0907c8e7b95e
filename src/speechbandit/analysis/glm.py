"""Binomial-logit GLMs of the outcome on arm x context, with separation handled.

:func:`fit_logit` fits any formula (statsmodels' formula syntax, outcome column
``outcome``) to a data frame given as ``{column: values}``; :func:`fit_glm`
builds that frame from an interaction table for one condition and fits the
paper's model by default::

    outcome ~ arm + crowd + group + ask_direction + motivation
              + arm:crowd + arm:group + arm:ask_direction + arm:motivation

Categorical columns are treatment-coded against the paper's baselines (arm
SC, crowd no, group group, ask_direction no, motivation function).  Sparse
arm-context cells make two kinds of trouble, both reported rather than fatal:

* columns of the design that are linear combinations of earlier ones (an
  interaction level that never occurs, say) are *singular*: they are dropped
  before fitting and reported with no estimate, like R's ``NA`` rows;
* (quasi-)separation drives maximum-likelihood estimates to infinity: the
  linear-programming test of Konis (2007) (:func:`detect_separation`, scipy's
  ``linprog``) says which terms diverge, and they are flagged.

Firth's bias-reduced logistic regression (:func:`firth_logit`) maximises the
likelihood penalised by the Jeffreys prior, ``l(beta) + log|I(beta)| / 2``,
which has finite estimates under separation; :func:`fit_glm` fits it beside
the plain GLM so the two can be compared.  Its standard errors follow logistf,
``sqrt(diag(inv(X' W X)))`` at the estimate (firthmodels reports those of the
augmented information ``X' W (1 + h) X``, 1-10% smaller).

References
----------
Firth, D. (1993). Bias reduction of maximum likelihood estimates. Biometrika 80(1).
Heinze, G. and Schemper, M. (2002). A solution to the problem of separation in
logistic regression. Statistics in Medicine 21(16).
Konis, K. (2007). Linear programming algorithms for detecting separated data in
binary logistic regression models. DPhil thesis, University of Oxford.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Mapping, Sequence
from typing import Any, Final

import attrs
import numpy as np
import numpy.typing as npt
from scipy import special, stats

from .._extras import require
from ..arms import SPEECH_ARMS
from ..checks import number
from ..errors import InvalidArgumentError
from .interaction_table import InteractionTable

__all__ = [
    "BINOMIAL",
    "PAPER_BASELINES",
    "PAPER_FORMULA",
    "QUASI_BINOMIAL",
    "SEPARATION_RULE",
    "FirthFit",
    "GLMResult",
    "GLMTerm",
    "Separation",
    "adapt_formula",
    "aliased_columns",
    "detect_separation",
    "firth_logit",
    "fit_glm",
    "fit_logit",
    "formula_columns",
]

#: The paper's model of each condition's outcome.
PAPER_FORMULA: Final = (
    "outcome ~ arm + crowd + group + ask_direction + motivation"
    " + arm:crowd + arm:group + arm:ask_direction + arm:motivation"
)
#: The paper's reference levels for treatment coding.
PAPER_BASELINES: Final[Mapping[str, str]] = {
    "arm": "SC",
    "crowd": "no",
    "group": "group",
    "ask_direction": "no",
    "motivation": "function",
}

Array = npt.NDArray[np.float64]
_SPEECH_ORDER: Final = {arm.name: i for i, arm in enumerate(SPEECH_ARMS)}


@attrs.frozen
class FirthFit:
    """Firth's penalised-likelihood logistic regression fit.

    ``se`` follows logistf: ``sqrt(diag(inv(X' W X)))`` at the estimate (the
    Fisher information of the plain likelihood), not the augmented information
    the iteration steps with.  ``score`` is the largest absolute entry of the
    penalised (modified) score at the estimate; ``converged`` says it fell below
    ``tol``.
    """

    coef: Array
    se: Array
    penalized_loglik: float
    loglik: float
    iterations: int
    converged: bool
    score: float = math.nan


def _penalized(x: Array, y: Array, beta: Array) -> tuple[float, float]:
    eta = x @ beta
    loglik = float(np.sum(y * eta - np.logaddexp(0.0, eta)))
    p = special.expit(eta)
    w = p * (1.0 - p)
    sign, logdet = np.linalg.slogdet(x.T @ (w[:, None] * x))
    if sign <= 0 or not math.isfinite(logdet):
        return -math.inf, loglik
    return loglik + 0.5 * float(logdet), loglik


def _firth_parts(x: Array, y: Array, beta: Array) -> tuple[Array, Array, Array, Array]:
    """Probabilities, weights, leverages and the penalised score at ``beta``."""
    p = special.expit(x @ beta)
    w = p * (1.0 - p)
    # h = diag(W^1/2 X (X'WX)^-1 X' W^1/2): the squared row norms of Q in W^1/2 X = QR,
    # stable where the weights of separated rows underflow.
    q, _ = np.linalg.qr(np.sqrt(w)[:, None] * x)
    hat = np.einsum("ij,ij->i", q, q)
    score = x.T @ (y - p + hat * (0.5 - p))
    return p, w, hat, score


def firth_logit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    max_iter: int = 200,
    tol: float = 1e-8,
    max_halvings: int = 60,
    fractional: bool = False,
) -> FirthFit:
    """Firth's bias-reduced logistic regression: Newton steps on the penalised likelihood.

    Maximises ``l(beta) + log|X' W X| / 2``, whose gradient is the modified score
    ``U*(beta) = X' (y - p + h (1/2 - p))``, with ``h`` the diagonal of the hat
    matrix ``W^{1/2} X (X' W X)^{-1} X' W^{1/2}``.  Each step solves the
    augmented information ``X' W (1 + h) X`` against ``U*`` (as brglm and
    logistf's variants do), which keeps the step stable where one observation
    alone fixes a coefficient (leverage 1); a step that lowers the penalised
    likelihood is halved until it does not, and no cap bounds a step, so the
    estimate follows a separated direction as far as the penalty allows.  The
    iteration has converged when every entry of ``U*`` is below ``tol``.
    Standard errors follow logistf: ``sqrt(diag(inv(X' W X)))``.

    Parameters
    ----------
    x : array_like
        ``(n, p)`` design matrix of full column rank (include the intercept column).
    y : array_like
        ``n`` outcomes, each 0 or 1.
    max_iter, tol, max_halvings
        Newton iterations, the convergence threshold on the largest entry of the
        penalised score, and the halvings allowed per step.
    fractional : bool
        Also take outcomes in [0, 1] (graded or composite rewards): the same Newton
        steps on the penalised Bernoulli quasi-likelihood.  The off-policy reward
        model uses it; the estimates are then predictions, not a study's inference.

    Examples
    --------
    A 2x2 table with an empty cell: plain maximum likelihood diverges, Firth's
    estimate is the log odds ratio with 1/2 added to every cell.

    >>> import numpy as np
    >>> x = np.column_stack([np.ones(12), np.repeat([0.0, 1.0], 6)])
    >>> y = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1], dtype=float)
    >>> fit = firth_logit(x, y)
    >>> round(float(fit.coef[1]), 6), round(float(np.log(6.5 * 3.5 / (0.5 * 3.5))), 6)
    (2.564949, 2.564949)

    One observation alone (leverage 1): the answer is log 3.

    >>> fit = firth_logit(np.ones((1, 1)), np.array([1.0]))
    >>> fit.converged, round(float(fit.coef[0]), 12) == round(float(np.log(3)), 12)
    (True, True)
    """
    design = np.asarray(x, dtype=np.float64)
    outcome = np.asarray(y, dtype=np.float64)
    if design.ndim != 2 or outcome.ndim != 1 or design.shape[0] != outcome.shape[0]:
        raise InvalidArgumentError("x must be (n, p) and y of length n")
    if design.shape[0] == 0 or design.shape[1] == 0:
        raise InvalidArgumentError("need at least one row and one column")
    if not np.all(np.isfinite(design)):
        raise InvalidArgumentError("the design matrix has non-finite entries")
    if fractional:
        if not np.all((outcome >= 0) & (outcome <= 1)):
            raise InvalidArgumentError("outcomes must be in [0, 1]")
    elif not np.all((outcome == 0) | (outcome == 1)):
        raise InvalidArgumentError("outcomes must be 0 or 1")
    if np.linalg.matrix_rank(design) < design.shape[1]:
        raise InvalidArgumentError("the design matrix is not of full column rank")
    max_iter = int(number(integer=True, low=1)("max_iter", max_iter))
    max_halvings = int(number(integer=True, low=0)("max_halvings", max_halvings))
    tol = number(low=0, low_open=True)("tol", tol)

    beta = np.zeros(design.shape[1])
    current, _ = _penalized(design, outcome, beta)
    converged = False
    iteration = 0
    _, w, hat, score = _firth_parts(design, outcome, beta)
    largest = float(np.max(np.abs(score)))
    while iteration < max_iter:
        if largest < tol:
            converged = True
            break
        iteration += 1
        augmented = design.T @ ((w * (1.0 + hat))[:, None] * design)
        step = np.linalg.solve(augmented, score)
        size = 1.0
        for _ in range(max_halvings + 1):
            candidate, _ = _penalized(design, outcome, beta + size * step)
            if candidate >= current - 1e-12 * max(1.0, abs(current)):
                break
            size /= 2.0
        else:
            break  # no step uphill is left: the optimum to machine precision, or a stall
        beta = beta + size * step
        current = candidate
        _, w, hat, score = _firth_parts(design, outcome, beta)
        largest = float(np.max(np.abs(score)))
    converged = converged or largest < tol
    p = special.expit(design @ beta)
    info = design.T @ ((p * (1.0 - p))[:, None] * design)
    with np.errstate(invalid="ignore"):
        se = np.sqrt(np.diag(np.linalg.pinv(info)))
    penalized, loglik = _penalized(design, outcome, beta)
    return FirthFit(
        coef=beta,
        se=se,
        penalized_loglik=penalized,
        loglik=loglik,
        iterations=iteration,
        converged=converged,
        score=largest,
    )


#: The name of the rule that flags separated terms, as the report prints it.
SEPARATION_RULE: Final = "linear-programming separation test (Konis 2007)"
#: The family of a GLM of a 0/1 outcome.
BINOMIAL: Final = "binomial"
#: The family of a GLM of a graded or composite outcome in [0, 1].
QUASI_BINOMIAL: Final = (
    "quasi-binomial (fractional logit, Papke-Wooldridge; dispersion from Pearson's chi2)"
)


@attrs.frozen
class Separation:
    """What the linear-programming separation test found in a design.

    ``separated`` says whether maximum likelihood has no finite estimate
    (complete or quasi-complete separation); ``infinite`` holds the indices of
    the columns whose estimates diverge, ``rows`` those of the observations a
    separating direction fits perfectly.
    """

    separated: bool
    infinite: tuple[int, ...]
    rows: tuple[int, ...]
    rule: str = SEPARATION_RULE


def _separable_rows(z: Array) -> npt.NDArray[np.intp]:
    """The rows ``i`` some direction ``d`` with ``Z d >= 0`` fits strictly (``z_i d > 0``).

    One linear program over ``(d, t)``: ``d`` free, ``0 <= t_i <= 1``, ``t_i <= z_i d``
    and ``Z d >= 0``, maximising ``sum t``.  A direction in the relative interior of
    the cone ``{d : Z d >= 0}`` fits every separable row strictly, and scaled up it
    makes each such ``t_i`` 1, so at the optimum ``t`` is 1 on the separable rows and
    0 elsewhere.
    """
    from scipy import optimize, sparse

    n, k = z.shape
    zs = sparse.csr_array(z)
    upper = sparse.vstack(
        [
            sparse.hstack([-zs, sparse.csr_array((n, n))]),
            sparse.hstack([-zs, sparse.identity(n, format="csr")]),
        ],
        format="csr",
    )
    bounds = [(None, None)] * k + [(0.0, 1.0)] * n
    cost = np.concatenate([np.zeros(k), -np.ones(n)])
    result = optimize.linprog(cost, A_ub=upper, b_ub=np.zeros(2 * n), bounds=bounds, method="highs")
    if result.status != 0:  # pragma: no cover - the LP is feasible (d = 0) and bounded
        raise InvalidArgumentError(f"the separation test's linear program failed: {result.message}")
    return np.flatnonzero(np.asarray(result.x, dtype=np.float64)[k:] > 0.5)


def detect_separation(x: npt.ArrayLike, y: npt.ArrayLike) -> Separation:
    """Which coefficients of a logistic regression diverge: the LP test of Konis (2007).

    With ``z_i = (2 y_i - 1) x_i``, the maximum-likelihood estimate is infinite
    exactly when some direction ``d != 0`` has ``z_i d >= 0`` for every row: moving
    along it never lowers the likelihood.  A linear program (scipy's ``linprog``)
    finds the rows such directions can fit strictly (the separated rows; none: the
    estimate exists).  The separating directions then span the directions that
    keep ``z_i d = 0`` on every other row, and a coefficient diverges when some
    separating direction moves it: when that subspace is not orthogonal to its axis.

    Parameters
    ----------
    x : array_like
        ``(n, p)`` design matrix of full column rank.
    y : array_like
        ``n`` outcomes, each 0 or 1.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.column_stack([np.ones(6), [0, 0, 0, 0, 1, 1], [0, 0, 1, 1, 0, 1]])
    >>> y = np.array([0, 1, 0, 1, 1, 1])  # where the second column is 1, always a success
    >>> found = detect_separation(x, y)
    >>> found.separated, found.infinite, found.rows
    (True, (1,), (4, 5))
    """
    design = np.asarray(x, dtype=np.float64)
    outcome = np.asarray(y, dtype=np.float64)
    if design.ndim != 2 or outcome.shape != (design.shape[0],):
        raise InvalidArgumentError("x must be (n, p) and y of length n")
    if not np.all((outcome == 0) | (outcome == 1)):
        raise InvalidArgumentError("outcomes must be 0 or 1")
    if not np.all(np.isfinite(design)):
        raise InvalidArgumentError("the design matrix has non-finite entries")
    # Scale the columns so the solver's tolerances mean the same for every column.
    scale = np.max(np.abs(design), axis=0)
    scale[scale == 0] = 1.0
    z = (2.0 * outcome - 1.0)[:, None] * (design / scale)
    strict = _separable_rows(z)
    if strict.size == 0:
        return Separation(False, (), ())
    rest = np.delete(z, strict, axis=0)
    k = design.shape[1]
    if rest.shape[0] == 0:
        infinite = list(range(k))
    else:
        _, singular, vt = np.linalg.svd(rest)
        rank = int(np.sum(singular > singular[0] * max(rest.shape) * 1e-12))
        null = vt[rank:]  # an orthonormal basis of {d : z_i d = 0 on the other rows}
        infinite = [j for j in range(k) if float(np.linalg.norm(null[:, j])) > 1e-8]
    return Separation(True, tuple(infinite), tuple(int(i) for i in strict))


def aliased_columns(x: npt.ArrayLike, *, tol: float = 1e-7) -> list[int]:
    """Indices of columns that are (numerically) linear combinations of earlier columns.

    Like R's ``lm``/``glm``, columns are taken in order, so the later of two
    collinear columns is the one reported (and given no estimate).

    Examples
    --------
    >>> aliased_columns([[1, 0, 1, 0], [1, 1, 2, 0], [1, 0, 1, 0]])
    [2, 3]
    """
    design = np.asarray(x, dtype=np.float64)
    if design.ndim != 2:
        raise InvalidArgumentError("x must be a 2-D array")
    basis = np.empty((design.shape[0], 0))
    aliased = []
    for j in range(design.shape[1]):
        column = design[:, j]
        norm = float(np.linalg.norm(column))
        if norm == 0.0:
            aliased.append(j)
            continue
        residual = column - basis @ (basis.T @ column)
        residual -= basis @ (basis.T @ residual)
        size = float(np.linalg.norm(residual))
        if size <= tol * norm:
            aliased.append(j)
        else:
            basis = np.column_stack([basis, residual / size])
    return aliased


@attrs.frozen
class GLMTerm:
    """One coefficient of the GLM, with Firth's estimate beside it.

    ``flag`` is ``""``, ``"separation"`` (its maximum-likelihood estimate is
    infinite, by the linear-programming test :func:`detect_separation`) or
    ``"singular"`` (aliased: no estimate, like R's NA).
    """

    name: str
    beta: float
    se: float
    z: float
    p: float
    odds_ratio: float
    flag: str
    firth_beta: float
    firth_se: float
    firth_z: float
    firth_p: float

    def interval(self, level: float = 0.95, *, firth: bool = False) -> tuple[float, float]:
        """Wald interval for beta (Firth's with ``firth=True``)."""
        if not 0 < level < 1:
            raise InvalidArgumentError(f"level must be in (0, 1), got {level!r}")
        quantile = float(stats.norm.ppf(0.5 + level / 2))
        beta, se = (self.firth_beta, self.firth_se) if firth else (self.beta, self.se)
        return beta - quantile * se, beta + quantile * se


@attrs.frozen
class GLMResult:
    """A fitted binomial-logit GLM: coefficient table, fit statistics and diagnostics.

    ``converged`` is False when statsmodels' IRLS did not converge, and
    ``perfect_separation`` True when it detected (quasi-)perfect prediction;
    ``data_separated`` is the linear-programming test's verdict on the whole
    design, and ``separation_rule`` names the rule that flagged the terms;
    ``notes`` holds every warning statsmodels gave, as text.  ``family`` is
    :data:`BINOMIAL` for a 0/1 outcome and :data:`QUASI_BINOMIAL` for a graded or
    composite one (values in [0, 1]): a fractional logit whose standard errors use the
    Pearson dispersion, with no separation test, no Firth fit and no AIC (NaN), since
    those are defined for 0/1 outcomes only.
    """

    formula: str
    terms: tuple[GLMTerm, ...]
    nobs: int
    dropped: int
    null_deviance: float
    null_df: int
    residual_deviance: float
    residual_df: int
    aic: float
    converged: bool
    perfect_separation: bool
    firth_converged: bool
    baselines: Mapping[str, str]
    notes: tuple[str, ...]
    data_separated: bool = False
    separation_rule: str = SEPARATION_RULE
    family: str = BINOMIAL

    def term(self, name: str) -> GLMTerm:
        """The term called ``name`` (as statsmodels names it, e.g. ``arm[T.ND]:crowd[T.yes]``)."""
        for term in self.terms:
            if term.name == name:
                return term
        raise InvalidArgumentError(f"no term {name!r}; terms are {[t.name for t in self.terms]}")

    @property
    def separated(self) -> tuple[str, ...]:
        """Names of the terms whose maximum-likelihood estimates diverge (separation)."""
        return tuple(t.name for t in self.terms if t.flag == "separation")

    @property
    def singular(self) -> tuple[str, ...]:
        """Names of the singular (aliased, NA) terms."""
        return tuple(t.name for t in self.terms if t.flag == "singular")


def _level_key(level: str) -> tuple[int, str]:
    # The study's arms in their order (SC SD NC ND FC FD), anything else sorted after.
    return (_SPEECH_ORDER.get(level, len(_SPEECH_ORDER)), level)


def _categorical_frame(
    data: Mapping[str, Sequence[Any]], baselines: Mapping[str, str] | None
) -> tuple[Any, dict[str, str], list[str]]:
    pd = require("pandas", "analysis")
    if "outcome" not in data:
        raise InvalidArgumentError("the data need an 'outcome' column of 0/1 values")
    lengths = {len(values) for values in data.values()}
    if len(lengths) != 1:
        raise InvalidArgumentError("every column must have the same length")
    explicit = baselines is not None
    wanted = dict(PAPER_BASELINES if baselines is None else baselines)
    used: dict[str, str] = {}
    notes: list[str] = []
    frame: dict[str, Any] = {}
    for column, values in data.items():
        values = list(values)
        if column == "outcome":
            if any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1
                for v in values
            ):
                raise InvalidArgumentError("outcome values must be 0 or 1, or fractions in [0, 1]")
            frame[column] = np.asarray(values, dtype=np.float64)
            continue
        present = [v for v in values if v is not None]
        if all(isinstance(v, str) for v in present):
            levels = sorted(set(present), key=_level_key)
            base = wanted.get(column)
            if base is not None and base not in levels:
                if explicit:
                    raise InvalidArgumentError(
                        f"baseline {base!r} of {column!r} does not occur; levels are {levels}"
                    )
                if levels:
                    notes.append(
                        f"baseline {base!r} of {column!r} does not occur; used {levels[0]!r}"
                    )
                base = None
            if base is not None:
                levels.remove(base)
                levels.insert(0, base)
            if levels:
                used[column] = levels[0]
            frame[column] = pd.Categorical(values, categories=levels)
        else:
            try:
                frame[column] = np.asarray(
                    [np.nan if v is None else float(v) for v in values], dtype=np.float64
                )
            except (TypeError, ValueError) as exc:
                raise InvalidArgumentError(f"column {column!r} mixes text and numbers") from exc
    unknown = [c for c in (baselines or {}) if c not in data]
    if explicit and unknown:
        raise InvalidArgumentError(f"baselines name unknown column(s) {unknown}")
    return pd.DataFrame(frame), used, notes


_CALL_OR_ATTRIBUTE = re.compile(
    r"(?<![A-Za-z0-9_.])([A-Za-z_][A-Za-z0-9_]*)(?![A-Za-z0-9_]*\s*[(.])"
)
_STRINGS = re.compile(r"'[^']*'|\"[^\"]*\"")


def formula_columns(formula: str) -> tuple[str, ...]:
    """The data columns a formula's right-hand side names, in order of appearance.

    Function names (``C(...)``, ``np.log(...)``) and quoted levels are not columns.

    Examples
    --------
    >>> formula_columns("outcome ~ arm * crowd + C(motivation, Treatment('function'))")
    ('arm', 'crowd', 'motivation')
    """
    if not isinstance(formula, str) or "~" not in formula:
        raise InvalidArgumentError(f"formula must look like 'outcome ~ terms', got {formula!r}")
    right = _STRINGS.sub("", formula.split("~", 1)[1])
    names = [
        m.group(1)
        for m in _CALL_OR_ATTRIBUTE.finditer(right)
        if m.group(1) not in ("Treatment", "Sum", "Poly", "Diff", "Helmert")
    ]
    return tuple(dict.fromkeys(names))


def adapt_formula(formula: str, available: Sequence[str]) -> tuple[str, tuple[str, ...]]:
    """Drop the terms of ``formula`` that name a column not in ``available``.

    Returns the reduced formula and the columns that were missing (empty when
    nothing was dropped).  Terms are the ``+``-separated parts of the right-hand
    side; if none is left, the model is ``outcome ~ 1``.

    Examples
    --------
    >>> adapt_formula(PAPER_FORMULA, ["arm", "crowd", "group"])
    ('outcome ~ arm + crowd + group + arm:crowd + arm:group', ('ask_direction', 'motivation'))
    """
    left, right = formula.split("~", 1)
    present = set(available)
    missing = [c for c in formula_columns(formula) if c not in present]
    if not missing:
        return formula, ()
    kept = [
        term.strip()
        for term in right.split("+")
        if term.strip() and all(c in present for c in formula_columns("~" + term))
    ]
    return f"{left.strip()} ~ {' + '.join(kept) if kept else '1'}", tuple(missing)


def fit_logit(
    data: Mapping[str, Sequence[Any]],
    formula: str = PAPER_FORMULA,
    *,
    baselines: Mapping[str, str] | None = None,
    firth: bool = True,
) -> GLMResult:
    """Fit a binomial-logit GLM of ``outcome`` by a formula, with Firth's fit beside it.

    Parameters
    ----------
    data : Mapping[str, Sequence]
        Columns of equal length: ``outcome`` (0/1, or fractions in [0, 1]: then a
        quasi-binomial fractional logit, see :attr:`GLMResult.family`), text columns
        (treatment-coded categorical variables, ``None`` for missing) and numeric columns.
    formula : str
        A statsmodels (patsy-style) formula with ``outcome`` on the left.
    baselines : Mapping[str, str], optional
        Reference level per categorical column.  By default the paper's
        baselines, each used where its level occurs (else the first level, with a
        note); given explicitly, a missing level is an error.
    firth : bool
        Also fit Firth's penalised regression to the same (non-singular) design.

    Examples
    --------
    >>> import pytest; _ = pytest.importorskip("statsmodels")  # the analysis extra
    >>> data = {"outcome": [0, 1, 1, 0, 1, 1, 0, 1],
    ...         "arm": ["SC", "SC", "SC", "SC", "ND", "ND", "ND", "ND"]}
    >>> result = fit_logit(data, "outcome ~ arm")
    >>> [t.name for t in result.terms], round(result.term("arm[T.ND]").beta, 4)
    (['Intercept', 'arm[T.ND]'], 1.0986)
    >>> result.null_df, result.residual_df
    (7, 6)
    """
    if not isinstance(formula, str) or "~" not in formula:
        raise InvalidArgumentError(f"formula must look like 'outcome ~ terms', got {formula!r}")
    if formula.split("~", 1)[0].strip() != "outcome":
        raise InvalidArgumentError("the formula's left-hand side must be 'outcome'")
    missing = [c for c in formula_columns(formula) if c not in data]
    if missing:
        raise InvalidArgumentError(
            f"the formula names column(s) {', '.join(missing)} that the data lack; "
            f"the columns are {', '.join(c for c in data if c != 'outcome')}"
        )
    smf = require("statsmodels.formula.api", "analysis")
    sm = require("statsmodels.api", "analysis")
    frame, used, notes = _categorical_frame(data, baselines)
    if len(frame) == 0:
        raise InvalidArgumentError("no data to fit")
    try:
        model = smf.glm(formula, data=frame, family=sm.families.Binomial(), missing="drop")
    except Exception as exc:  # patsy/formulaic raise their own errors for bad formulas
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise InvalidArgumentError(f"cannot build the model: {reason}") from exc
    variables = set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", formula.split("~", 1)[1]))
    used = {k: v for k, v in used.items() if k in variables}
    names = list(model.exog_names)
    x = np.asarray(model.exog, dtype=np.float64)
    y = np.asarray(model.endog, dtype=np.float64)
    nobs = int(x.shape[0])
    if nobs == 0:
        raise InvalidArgumentError("no complete rows: every row misses a variable of the formula")
    aliased = set(aliased_columns(x))
    keep = [j for j in range(x.shape[1]) if j not in aliased]
    reduced = x[:, keep]

    # statsmodels warns (PerfectSeparationWarning, ConvergenceWarning, overflow) during the
    # fit and while computing its lazy statistics: record them all as notes instead.
    graded = bool(np.any((y != 0) & (y != 1)))
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        fit = sm.GLM(y, reduced, family=sm.families.Binomial()).fit(
            maxiter=100, scale="X2" if graded else None
        )
        params = np.asarray(fit.params, dtype=np.float64)
        bse = np.asarray(fit.bse, dtype=np.float64)
        deviance = float(fit.deviance)
        null_deviance = float(fit.null_deviance)
        converged = bool(getattr(fit, "converged", True))
    perfect_separation = False
    for warning in caught:
        kind = type(warning.message).__name__
        if kind == "ConvergenceWarning":
            converged = False
        if kind in ("PerfectSeparationWarning", "PerfectSeparationError"):
            perfect_separation = True
        text = f"{kind}: {str(warning.message).splitlines()[0]}"
        if text not in notes:
            notes.append(text)

    if graded:
        notes.append(
            "the outcome is graded (values in [0, 1]): fitted as a fractional logit, "
            f"{QUASI_BINOMIAL}; the separation test, Firth's fit and the AIC are for 0/1 "
            "outcomes and are left out"
        )
        separation = Separation(separated=False, infinite=(), rows=())
    else:
        separation = detect_separation(reduced, y)
    infinite = set(separation.infinite)
    firth_fit: FirthFit | None = None
    if firth and not graded:
        try:
            firth_fit = firth_logit(reduced, y)
        except (InvalidArgumentError, np.linalg.LinAlgError) as exc:
            notes.append(f"Firth fit failed: {exc}")

    terms: list[GLMTerm] = []
    nan = math.nan
    for j, name in enumerate(names):
        if j in aliased:
            terms.append(GLMTerm(name, nan, nan, nan, nan, nan, "singular", nan, nan, nan, nan))
            continue
        k = keep.index(j)
        beta, se = float(params[k]), float(bse[k])
        z = beta / se if math.isfinite(se) and se > 0 else nan
        p = float(2 * stats.norm.sf(abs(z))) if math.isfinite(z) else nan
        separated = k in infinite
        if firth_fit is not None:
            fb, fs = float(firth_fit.coef[k]), float(firth_fit.se[k])
            fz = fb / fs
            fp = float(2 * stats.norm.sf(abs(fz)))
        else:
            fb = fs = fz = fp = nan
        odds = math.exp(beta) if beta < 700 else math.inf
        terms.append(
            GLMTerm(name, beta, se, z, p, odds, "separation" if separated else "", fb, fs, fz, fp)
        )
    has_intercept = "Intercept" in names
    return GLMResult(
        formula=formula,
        terms=tuple(terms),
        nobs=nobs,
        dropped=len(frame) - nobs,
        null_deviance=null_deviance,
        null_df=nobs - 1 if has_intercept else nobs,
        residual_deviance=deviance,
        residual_df=nobs - len(keep),
        aic=math.nan if graded else deviance + 2 * len(keep),
        converged=converged,
        perfect_separation=perfect_separation,
        firth_converged=firth_fit is not None and firth_fit.converged,
        baselines=used,
        notes=tuple(notes),
        data_separated=separation.separated,
        family=QUASI_BINOMIAL if graded else BINOMIAL,
    )


def fit_glm(
    table: InteractionTable,
    condition: str,
    *,
    signal: str | None = None,
    formula: str | None = None,
    baselines: Mapping[str, str] | None = None,
    firth: bool = True,
) -> GLMResult:
    """Fit the GLM of one condition's outcome (default: the paper's model, as the data allow).

    Parameters
    ----------
    table : InteractionTable
        The interaction table.
    condition : str
        Which rows: ``"R_u"``, ``"R_c"``, ``"R_t"`` (cold start and bandit) or ``"uniform"``.
    signal : str, optional
        The outcome's reward signal; defaults to the condition's own.
    formula : str, optional
        A statsmodels formula; the frame has columns ``outcome``, ``arm``, ``phase``,
        ``rating`` and every context column.  A formula given here that names a column
        the table lacks (or never fills in this condition) is an error naming it.  By
        default the paper's :data:`PAPER_FORMULA`, with the terms of its missing
        columns dropped and one note in :attr:`GLMResult.notes` saying which.
    baselines, firth
        As in :func:`fit_logit`.
    """
    if signal is None:
        if condition == "uniform":
            raise InvalidArgumentError("the uniform condition needs a reward signal")
        signal = condition
    table.check_signal(signal)
    rows = [row for row in table.select(condition=condition) if row.rewards[signal] is not None]
    if not rows:
        raise InvalidArgumentError(f"no rows of condition {condition!r} scored under {signal}")
    data: dict[str, list[Any]] = {
        "outcome": [row.rewards[signal] for row in rows],
        "arm": [row.arm for row in rows],
        "phase": [row.phase for row in rows],
        "rating": [row.rating for row in rows],
    }
    for column in table.context_columns:
        values = [row.context.get(column) for row in rows]
        if any(v is not None for v in values):  # a column never filled in here is missing
            data[column] = values
    if formula is None:
        formula, missing = adapt_formula(PAPER_FORMULA, list(data))
        result = fit_logit(data, formula, baselines=baselines, firth=firth)
        if missing:
            note = (
                f"the paper's model needs column(s) {', '.join(missing)}, which this log "
                f"lacks for {condition}: their terms are dropped"
            )
            result = attrs.evolve(result, notes=(note, *result.notes))
        return result
    return fit_logit(data, formula, baselines=baselines, firth=firth)
