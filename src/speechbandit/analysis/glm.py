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
* quasi-separation drives maximum-likelihood estimates to infinity: terms with
  ``|beta| > 8`` and ``SE > 1000`` (or a non-finite SE) are flagged.

Firth's bias-reduced logistic regression (:func:`firth_logit`) maximises the
likelihood penalised by the Jeffreys prior, ``l(beta) + log|I(beta)| / 2``,
which has finite estimates under separation; :func:`fit_glm` fits it beside
the plain GLM so the two can be compared.

References
----------
Firth, D. (1993). Bias reduction of maximum likelihood estimates. Biometrika 80(1).
Heinze, G. and Schemper, M. (2002). A solution to the problem of separation in
logistic regression. Statistics in Medicine 21(16).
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
from ..errors import InvalidArgumentError
from .interaction_table import REWARD_SIGNALS, InteractionTable

__all__ = [
    "PAPER_BASELINES",
    "PAPER_FORMULA",
    "FirthFit",
    "GLMResult",
    "GLMTerm",
    "aliased_columns",
    "firth_logit",
    "fit_glm",
    "fit_logit",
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
#: Quasi-separation: |beta| above this with an SE above :data:`SEPARATION_SE`.
SEPARATION_BETA: Final = 8.0
SEPARATION_SE: Final = 1000.0

Array = npt.NDArray[np.float64]
_SPEECH_ORDER: Final = {arm.name: i for i, arm in enumerate(SPEECH_ARMS)}


@attrs.frozen
class FirthFit:
    """Firth's penalised-likelihood logistic regression fit."""

    coef: Array
    se: Array
    penalized_loglik: float
    loglik: float
    iterations: int
    converged: bool


def _penalized(x: Array, y: Array, beta: Array) -> tuple[float, float]:
    eta = x @ beta
    loglik = float(np.sum(y * eta - np.logaddexp(0.0, eta)))
    p = special.expit(eta)
    w = p * (1.0 - p)
    sign, logdet = np.linalg.slogdet(x.T @ (w[:, None] * x))
    if sign <= 0:
        return -math.inf, loglik
    return loglik + 0.5 * float(logdet), loglik


def firth_logit(
    x: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    max_iter: int = 100,
    tol: float = 1e-8,
    max_step: float = 5.0,
    max_halvings: int = 30,
) -> FirthFit:
    """Firth's bias-reduced logistic regression by Newton-Raphson with step halving.

    Solves the modified score equations ``X^T (y - p + h (1/2 - p)) = 0``, with
    ``h`` the diagonal of the hat matrix ``W^{1/2} X (X^T W X)^{-1} X^T W^{1/2}``;
    a step that lowers the penalised log-likelihood is halved until it does not.
    Standard errors are ``sqrt(diag(I(beta)^{-1}))``.

    Parameters
    ----------
    x : array_like
        ``(n, p)`` design matrix of full column rank (include the intercept column).
    y : array_like
        ``n`` outcomes, each 0 or 1.
    max_iter, tol, max_step, max_halvings
        Newton iterations, convergence threshold on the largest step and on the
        largest modified score, cap on any coefficient's change per step, and on
        the halvings per step.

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
    """
    design = np.asarray(x, dtype=np.float64)
    outcome = np.asarray(y, dtype=np.float64)
    if design.ndim != 2 or outcome.ndim != 1 or design.shape[0] != outcome.shape[0]:
        raise InvalidArgumentError("x must be (n, p) and y of length n")
    if design.shape[0] == 0 or design.shape[1] == 0:
        raise InvalidArgumentError("need at least one row and one column")
    if not np.all(np.isfinite(design)):
        raise InvalidArgumentError("the design matrix has non-finite entries")
    if not np.all((outcome == 0) | (outcome == 1)):
        raise InvalidArgumentError("outcomes must be 0 or 1")
    if np.linalg.matrix_rank(design) < design.shape[1]:
        raise InvalidArgumentError("the design matrix is not of full column rank")
    if max_iter < 1 or not tol > 0 or not max_step > 0:
        raise InvalidArgumentError("max_iter, tol and max_step must be positive")

    beta = np.zeros(design.shape[1])
    current, _ = _penalized(design, outcome, beta)
    converged = False
    iteration = 0
    while iteration < max_iter:
        iteration += 1
        p = special.expit(design @ beta)
        w = p * (1.0 - p)
        info = design.T @ (w[:, None] * design)
        covariance = np.linalg.inv(info)
        hat = w * np.einsum("ij,jk,ik->i", design, covariance, design)
        score = design.T @ (outcome - p + hat * (0.5 - p))
        step = covariance @ score
        largest = float(np.max(np.abs(step)))
        if largest > max_step:
            step *= max_step / largest
        if largest < tol and float(np.max(np.abs(score))) < tol:
            converged = True
            break
        for _ in range(max_halvings):
            candidate, _ = _penalized(design, outcome, beta + step)
            if candidate >= current - 1e-12:
                break
            step /= 2.0
        beta = beta + step
        current, _ = _penalized(design, outcome, beta)
        if float(np.max(np.abs(step))) < tol:
            converged = True
            break
    p = special.expit(design @ beta)
    info = design.T @ ((p * (1.0 - p))[:, None] * design)
    se = np.sqrt(np.diag(np.linalg.inv(info)))
    penalized, loglik = _penalized(design, outcome, beta)
    return FirthFit(
        coef=beta,
        se=se,
        penalized_loglik=penalized,
        loglik=loglik,
        iterations=iteration,
        converged=converged,
    )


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

    ``flag`` is ``""``, ``"separation"`` (quasi-separated: |beta| > 8 and SE >
    1000, or no finite SE) or ``"singular"`` (aliased: no estimate, like R's NA).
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
    ``notes`` holds every warning statsmodels gave, as text.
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

    def term(self, name: str) -> GLMTerm:
        """The term called ``name`` (as statsmodels names it, e.g. ``arm[T.ND]:crowd[T.yes]``)."""
        for term in self.terms:
            if term.name == name:
                return term
        raise InvalidArgumentError(f"no term {name!r}; terms are {[t.name for t in self.terms]}")

    @property
    def separated(self) -> tuple[str, ...]:
        """Names of the quasi-separated terms."""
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
            if any(v not in (0, 1) for v in values):
                raise InvalidArgumentError("outcome values must be 0 or 1")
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
        Columns of equal length: ``outcome`` (0/1), text columns (treatment-coded
        categorical variables, ``None`` for missing) and numeric columns.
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
    with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
        warnings.simplefilter("always")
        fit = sm.GLM(y, reduced, family=sm.families.Binomial()).fit(maxiter=100)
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

    firth_fit: FirthFit | None = None
    if firth:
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
        separated = not math.isfinite(se) or (abs(beta) > SEPARATION_BETA and se > SEPARATION_SE)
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
        aic=deviance + 2 * len(keep),
        converged=converged,
        perfect_separation=perfect_separation,
        firth_converged=firth_fit is not None and firth_fit.converged,
        baselines=used,
        notes=tuple(notes),
    )


def fit_glm(
    table: InteractionTable,
    condition: str,
    *,
    signal: str | None = None,
    formula: str = PAPER_FORMULA,
    baselines: Mapping[str, str] | None = None,
    firth: bool = True,
) -> GLMResult:
    """Fit the GLM of one condition's outcome (default: the paper's model).

    Parameters
    ----------
    table : InteractionTable
        The interaction table.
    condition : str
        Which rows: ``"R_u"``, ``"R_c"``, ``"R_t"`` (cold start and bandit) or ``"uniform"``.
    signal : str, optional
        The outcome's reward signal; defaults to the condition's own.
    formula, baselines, firth
        As in :func:`fit_logit`; the frame has columns ``outcome``, ``arm``,
        ``phase``, ``rating`` and every context column.
    """
    if signal is None:
        if condition == "uniform":
            raise InvalidArgumentError("the uniform condition needs a reward signal")
        signal = condition
    if signal not in REWARD_SIGNALS:
        raise InvalidArgumentError(f"unknown reward signal {signal!r}")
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
        data[column] = [row.context.get(column) for row in rows]
    result = fit_logit(data, formula, baselines=baselines, firth=firth)
    return result
