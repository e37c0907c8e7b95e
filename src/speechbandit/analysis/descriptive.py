"""Deprecated: Table 2 is :mod:`speechbandit.analysis.table2`, Table A1 :mod:`.table_a1`.

The old names keep working for one release, each with a ``DeprecationWarning``:
``descriptive_table`` is :func:`~speechbandit.analysis.table2.table2_from_log`,
``DescriptiveRow`` is :class:`~speechbandit.analysis.table2.Table2Row` (whose
fields are ``successes``/``cold_successes`` and whose rates are fractions, with
the paper's percentages as ``success_rate_pct``/``chosen_rate_pct``), and
``descriptive_csv``/``_markdown``/``_latex`` are ``table2_csv``/``_markdown``/``_latex``.
"""

from __future__ import annotations

import importlib
import warnings
from typing import Any

from .table2 import percent
from .table_a1 import (
    ComparisonRow,
    comparison_csv,
    comparison_latex,
    comparison_markdown,
    uniform_comparison,
)

__all__ = [
    "ComparisonRow",
    "comparison_csv",
    "comparison_latex",
    "comparison_markdown",
    "percent",
    "uniform_comparison",
]

from . import _DEPRECATED as DEPRECATED  # old name -> its replacement in .table2


def __getattr__(name: str) -> Any:
    new = DEPRECATED.get(name)
    if new is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(
        f"speechbandit.analysis.{name} is deprecated; use speechbandit.analysis.{new}",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(importlib.import_module(".table2", __package__), new)
