"""Moved to :mod:`speechbandit.demo` (the study wing); this path is kept one release."""

from __future__ import annotations

import importlib
import warnings
from typing import Any


def __getattr__(name: str) -> Any:
    """``speechbandit.robot.demo.X`` is ``speechbandit.demo.X``, with a DeprecationWarning."""
    demo = importlib.import_module("speechbandit.demo")
    if name not in demo.__all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(
        "speechbandit.robot.demo is deprecated and will be removed in the next release:"
        " import from speechbandit.demo",
        DeprecationWarning,
        stacklevel=2,
    )
    return getattr(demo, name)
