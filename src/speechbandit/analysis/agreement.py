"""Inter-coder agreement: Cohen's kappa for two coders, Fleiss' kappa for more.

Both come from :mod:`statsmodels.stats.inter_rater` (extra ``analysis``);
this module turns coders' labels into the tables those functions take.  The
paper reports Cohen's kappa = 0.53 for the annotated motivation.

Examples
--------
>>> import pytest; _ = pytest.importorskip("statsmodels")  # the analysis extra
>>> a = ["function", "function", "curiosity", "education", "function", "curiosity"]
>>> b = ["function", "curiosity", "curiosity", "education", "function", "function"]
>>> result = cohen_kappa(a, b)
>>> result.method, result.n_items, round(result.kappa, 4)
('cohen', 6, 0.4545)
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import attrs
import numpy as np

from .._extras import require
from ..errors import InvalidArgumentError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .interaction_table import InteractionTable

__all__ = [
    "Agreement",
    "SourceAgreement",
    "agreement",
    "cohen_kappa",
    "fleiss_kappa",
    "read_codes",
    "transcript_agreement",
]


@attrs.frozen
class Agreement:
    """A kappa coefficient, with a 95% interval where statsmodels gives one (Cohen)."""

    method: str
    kappa: float
    n_items: int
    n_coders: int
    categories: tuple[str, ...]
    lower: float = math.nan
    upper: float = math.nan


def _labels(ratings: Sequence[Sequence[str]]) -> tuple[np.ndarray, tuple[str, ...]]:
    rows = [list(row) for row in ratings]
    if not rows:
        raise InvalidArgumentError("need at least one coded item")
    width = len(rows[0])
    if width < 2:
        raise InvalidArgumentError("need at least two coders")
    for number, row in enumerate(rows, start=1):
        if len(row) != width:
            raise InvalidArgumentError(f"item {number} has {len(row)} codes, expected {width}")
        for code in row:
            if not isinstance(code, str) or not code.strip():
                raise InvalidArgumentError(f"item {number}: codes must be non-empty text")
    categories = tuple(sorted({code for row in rows for code in row}))
    index = {c: i for i, c in enumerate(categories)}
    return np.array([[index[c] for c in row] for row in rows], dtype=int), categories


def cohen_kappa(coder_a: Sequence[str], coder_b: Sequence[str]) -> Agreement:
    """Cohen's kappa of two coders' labels for the same items (unweighted)."""
    if len(coder_a) != len(coder_b):
        raise InvalidArgumentError(
            f"the coders labelled {len(coder_a)} and {len(coder_b)} items; need the same items"
        )
    codes, categories = _labels(list(zip(coder_a, coder_b, strict=True)))
    inter_rater = require("statsmodels.stats.inter_rater", "analysis")
    k = len(categories)
    table = np.zeros((k, k))
    np.add.at(table, (codes[:, 0], codes[:, 1]), 1)
    if k == 1:
        raise InvalidArgumentError("every code is the same category: kappa is undefined")
    with np.errstate(divide="ignore", invalid="ignore"):
        result = inter_rater.cohens_kappa(table)
    return Agreement(
        method="cohen",
        kappa=float(result.kappa),
        n_items=int(codes.shape[0]),
        n_coders=2,
        categories=categories,
        lower=float(result.kappa_low),
        upper=float(result.kappa_upp),
    )


def fleiss_kappa(ratings: Sequence[Sequence[str]]) -> Agreement:
    """Fleiss' kappa of items (rows) coded by the same number of coders (columns).

    Examples
    --------
    >>> import pytest; _ = pytest.importorskip("statsmodels")  # the analysis extra
    >>> ratings = [["a", "a", "a"], ["a", "b", "a"], ["b", "b", "b"], ["b", "b", "a"]]
    >>> round(fleiss_kappa(ratings).kappa, 4)
    0.3333
    """
    codes, categories = _labels(ratings)
    if len(categories) == 1:
        raise InvalidArgumentError("every code is the same category: kappa is undefined")
    inter_rater = require("statsmodels.stats.inter_rater", "analysis")
    counts, _ = inter_rater.aggregate_raters(codes, n_cat=len(categories))
    kappa = float(inter_rater.fleiss_kappa(counts, method="fleiss"))
    return Agreement(
        method="fleiss",
        kappa=kappa,
        n_items=int(codes.shape[0]),
        n_coders=int(codes.shape[1]),
        categories=categories,
    )


def agreement(ratings: Sequence[Sequence[str]]) -> Agreement:
    """Cohen's kappa for two coders (columns), Fleiss' kappa for three or more."""
    rows = [list(row) for row in ratings]
    _labels(rows)
    if len(rows[0]) == 2:
        return cohen_kappa([r[0] for r in rows], [r[1] for r in rows])
    return fleiss_kappa(rows)


def read_codes(path: str | Path) -> tuple[tuple[str, ...], list[list[str]]]:
    """Read a coding CSV: a header of coder names, then one row of labels per item.

    Returns the coder names and the items coded by every coder; an item with an
    empty cell is left out (kappa needs complete rows).
    """
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None or len(header) < 2:
            raise InvalidArgumentError(f"{path}: need a header with at least two coder names")
        rows: list[list[str]] = []
        for number, row in enumerate(reader, start=1):
            if len(row) != len(header):
                raise InvalidArgumentError(
                    f"{path}: row {number} has {len(row)} cells, expected {len(header)}"
                )
            cells = [cell.strip() for cell in row]
            if all(cells):
                rows.append(cells)
    if not rows:
        raise InvalidArgumentError(f"{path}: no item is coded by every coder")
    return tuple(header), rows


@attrs.frozen
class SourceAgreement:
    """How a signal's two sources agree on the same decisions (observers vs transcript).

    ``kappa`` is ``None`` when it is undefined: every decision got the same value
    from both sources.
    """

    signal: str
    other: str
    n_items: int
    observed: float
    kappa: Agreement | None


def transcript_agreement(table: InteractionTable) -> list[SourceAgreement]:
    """Cohen's kappa between each signal and its transcript-computed twin (``R_c_transcript``).

    When ``R_c`` (or ``R_t``, or any ``X``) comes from the observers' majority vote,
    the robot records the value computed from the transcript beside it as
    ``X_transcript``; this compares the two on every decision scored by both.
    Only 0/1 signals are compared (:meth:`InteractionTable.is_binary`): a pair with
    a graded value is left out (the report says so).

    Examples
    --------
    >>> import pytest; _ = pytest.importorskip("statsmodels")  # the analysis extra
    >>> from speechbandit.analysis import InteractionTable
    >>> rows = [{"arm": "SC", "phase": "bandit", "condition": "R_c", "R_c": a,
    ...          "R_c_transcript": b} for a, b in [(1, 1), (0, 0), (1, 0), (0, 0), (1, 1)]]
    >>> [(r.signal, r.n_items, r.observed, round(r.kappa.kappa, 4))
    ...  for r in transcript_agreement(InteractionTable.from_rows(rows))]
    [('R_c', 5, 0.8, 0.6154)]
    """
    results = []
    for signal in table.signals:
        twin = f"{signal}_transcript"
        if twin not in table.signals:
            continue
        if not (table.is_binary(signal) and table.is_binary(twin)):
            continue  # Cohen's kappa of 0/1 judgements: a graded signal is left out
        pairs = [
            (a, b)
            for row in table
            if (a := row.outcome(signal)) is not None and (b := row.outcome(twin)) is not None
        ]
        if not pairs:
            continue
        observed = sum(a == b for a, b in pairs) / len(pairs)
        kappa = None
        if len({v for pair in pairs for v in pair}) > 1:
            kappa = cohen_kappa([str(a) for a, _ in pairs], [str(b) for _, b in pairs])
        results.append(SourceAgreement(signal, twin, len(pairs), observed, kappa))
    return results
