"""Deprecated: the interaction table is :mod:`speechbandit.analysis.interaction_table`.

Its names stay importable from here for one release, each with a ``DeprecationWarning``.
"""

from __future__ import annotations

import warnings
from typing import Any

from . import interaction_table as _new

__all__: list[str] = []


def __getattr__(name: str) -> Any:
    if name not in _new.__all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(
        "speechbandit.analysis.table is deprecated; use speechbandit.analysis.interaction_table",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(_new, name)
