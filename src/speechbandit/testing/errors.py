"""The testing kit's one exception, defined in :mod:`speechbandit.errors`."""

from __future__ import annotations

from ..errors import ConformanceError

__all__ = ["ConformanceError"]
