"""Optional dependencies: import them with an error that names the extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

__all__ = ["require"]


def require(module: str, extra: str) -> ModuleType:
    """Import ``module``, or raise :class:`MissingExtraError` naming ``extra``.

    Examples
    --------
    >>> require("json", "none").dumps([1])
    '[1]'
    >>> require("nope", "plot")
    Traceback (most recent call last):
    ...
    speechbandit.errors.MissingExtraError: nope is missing: pip install 'speechbandit[plot]'
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{module} is missing: pip install 'speechbandit[{extra}]'", name=module
        ) from exc
