"""Optional dependencies: import them with an error that names the extra to install.

speechbandit is installed from a clone of its repository (it is not on PyPI), so
the message says how to add an extra there: ``pip install '.[serial]'`` run in
the clone, or ``pip install 'speechbandit[serial] @ file:///path/to/clone'``.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

__all__ = ["install_hint", "require"]


def install_hint(extra: str) -> str:
    """The one line that tells a user how to add ``extra`` to an install from a clone.

    Examples
    --------
    >>> install_hint("serial")
    "pip install '.[serial]' (in a clone of speechbandit)"
    """
    return f"pip install '.[{extra}]' (in a clone of speechbandit)"


def require(module: str, extra: str) -> ModuleType:
    """Import ``module``, or raise :class:`MissingExtraError` naming ``extra``.

    Examples
    --------
    >>> require("json", "none").dumps([1])
    '[1]'
    >>> require("nope", "plot")
    Traceback (most recent call last):
    ...
    speechbandit.errors.MissingExtraError: nope is missing, it comes with the extra 'plot': pip install '.[plot]' (in a clone of speechbandit)
    """  # noqa: E501
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{module} is missing, it comes with the extra {extra!r}: {install_hint(extra)}",
            name=module,
        ) from exc
