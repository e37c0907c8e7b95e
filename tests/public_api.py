"""The package's public surface, found by walking it (shared by the tree and conventions tests)."""

from __future__ import annotations

import functools
import importlib
import pkgutil
from types import ModuleType

import speechbandit


@functools.cache
def public_modules() -> tuple[ModuleType, ...]:
    """Every importable speechbandit module whose dotted path has no ``_private`` part."""
    names = ["speechbandit"] + [
        info.name for info in pkgutil.walk_packages(speechbandit.__path__, "speechbandit.")
    ]
    return tuple(
        importlib.import_module(name)
        for name in sorted(names)
        if not any(part.startswith("_") for part in name.split("."))
    )


def public_names(module: ModuleType) -> list[str]:
    """The names a module offers: its ``__all__``, else what it defines without a leading ``_``."""
    if hasattr(module, "__all__"):
        return [name for name in module.__all__ if not name.startswith("__")]
    return [
        name
        for name, value in vars(module).items()
        if not name.startswith("_") and getattr(value, "__module__", None) == module.__name__
    ]
