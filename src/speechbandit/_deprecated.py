"""Old public names kept one release: a module ``__getattr__`` that warns and forwards."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from typing import Any


def renamed_names(
    module: str,
    namespace: Mapping[str, Any],
    renamed: Mapping[str, str],
    then: Callable[[str], Any] | None = None,
) -> Callable[[str], Any]:
    """A module ``__getattr__``: ``renamed`` old name -> new name in ``namespace``, with a warning.

    Names it does not know go to ``then`` (another ``__getattr__``), else AttributeError.

    Examples
    --------
    >>> import warnings
    >>> lookup = renamed_names("m", {"new": 1}, {"old": "new"})
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     lookup("old")
    1
    >>> str(caught[0].message)
    'm.old is deprecated and will be removed in the next release: use m.new'
    """

    def __getattr__(name: str) -> Any:
        if name in renamed:
            new = renamed[name]
            warnings.warn(
                f"{module}.{name} is deprecated and will be removed in the next release:"
                f" use {module}.{new}",
                DeprecationWarning,
                stacklevel=2,
            )
            return namespace[new]
        if then is not None:
            return then(name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
