"""TOML files read by speechbandit (robot.toml, sweep.toml), with bounded nesting.

``tomllib`` recurses once per level of nested arrays and inline tables, so a
file nested a few thousand levels deep raised a raw ``RecursionError``; and a
parsed document nested deeper than any setting makes no sense either. Both are
the caller's error class, naming the file.
"""

from __future__ import annotations

import tomllib
from typing import Any, Final

__all__ = ["MAX_TOML_DEPTH", "parse_toml"]

#: The deepest nesting of tables, arrays and inline tables a settings file may have.
MAX_TOML_DEPTH: Final = 32


def parse_toml(text: str, *, name: str, error: type[Exception]) -> dict[str, Any]:
    """Parse ``text`` (the file ``name``) as TOML, raising ``error`` on anything wrong.

    Examples
    --------
    >>> parse_toml("a = [[1]]", name="x.toml", error=ValueError)
    {'a': [[1]]}
    >>> parse_toml("a = " + "[" * 40 + "]" * 40, name="x.toml", error=ValueError)
    Traceback (most recent call last):
    ...
    ValueError: x.toml: nested more than 32 levels deep (tables, arrays and inline tables)
    """
    too_deep = (
        f"{name}: nested more than {MAX_TOML_DEPTH} levels deep (tables, arrays and inline tables)"
    )
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{name}: not valid TOML: {exc}") from None
    except RecursionError:
        raise error(too_deep) from None
    # An explicit stack: the check itself must not recurse.
    stack: list[tuple[object, int]] = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if depth > MAX_TOML_DEPTH:
            raise error(too_deep)
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)
    return data
