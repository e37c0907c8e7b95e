"""One way to check what a public call is given.

Every public entry point checks its numbers, names and flags with these
helpers, so the library accepts the same values everywhere: any
:class:`numbers.Real` (numpy scalars and :class:`fractions.Fraction` too) for a
number, any :class:`numbers.Integral` for a count, never a :class:`bool`, never
a value whose conversion overflows, and one message shape naming the argument::

    'forgetting' must be in (0, 1], got 1.5

A :class:`Number` is built once and then called, either as a plain function
(``FORGETTING("forgetting", value)``) or as an attrs validator
(``attrs.field(validator=number(...))``), in the style of attrs' own
validators.

Examples
--------
>>> from speechbandit.checks import number
>>> number(low=0, high=1, low_open=True)("forgetting", 0.5)
0.5
>>> number(integer=True, low=0)("pulls_per_arm", 3)
3
>>> number(integer=True, low=0, high=100)("n", True)
Traceback (most recent call last):
...
speechbandit.errors.InvalidArgumentError: 'n' must be a whole number in [0, 100], got True
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Collection
from typing import Any, Final, TypeVar, overload

import attrs

from .errors import InvalidArgumentError

__all__ = [
    "MAX_COUNT",
    "Number",
    "check_choice",
    "check_flag",
    "check_text",
    "number",
]

#: The largest count any speechbandit argument accepts (visitors, pulls,
#: rounds, replications...): far beyond any deployment, far below what makes
#: numpy or a stored policy overflow.
MAX_COUNT: Final = 10**12

E = TypeVar("E", bound=InvalidArgumentError)


@attrs.frozen
class Number:
    """A reusable check that a value is a number in a range.

    Call it as ``check(name, value)`` to get the value back as a ``float``
    (or an ``int`` when ``integer``), or give it to ``attrs.field`` as a
    validator. ``error`` is the :class:`InvalidArgumentError` subclass raised.
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    finite: bool = True
    error: type[InvalidArgumentError] = InvalidArgumentError

    def describe(self) -> str:
        """What the check accepts, in words (``"a number in (0, 1]"``)."""
        kind = "a whole number" if self.integer else "a number"
        if self.low is not None and self.high is not None:
            left = "(" if self.low_open else "["
            right = ")" if self.high_open else "]"
            return f"{kind} in {left}{_show(self.low)}, {_show(self.high)}{right}"
        if self.low is not None:
            return f"{kind} {'>' if self.low_open else '>='} {_show(self.low)}"
        if self.high is not None:
            return f"{kind} {'<' if self.high_open else '<='} {_show(self.high)}"
        return ("a finite " if self.finite and not self.integer else "") + kind

    def _fail(self, name: str, value: object) -> InvalidArgumentError:
        return self.error(f"{name!r} must be {self.describe()}, got {value!r}")

    @overload
    def __call__(self, name: str, value: object) -> float: ...
    @overload
    def __call__(self, name: object, value: attrs.Attribute[Any], extra: object) -> None: ...
    def __call__(self, name: object, value: object, extra: object = attrs.NOTHING) -> Any:
        if extra is not attrs.NOTHING:  # used as an attrs validator: (instance, attribute, value)
            assert isinstance(value, attrs.Attribute)
            self.check(value.name, extra)
            return None
        return self.check(str(name), value)

    def check(self, name: str, value: object) -> Any:
        """``value`` as a float (an int when ``integer``), or the error naming ``name``."""
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise self._fail(name, value)
        if self.integer:
            if not isinstance(value, numbers.Integral):
                raise self._fail(name, value)
            whole = int(value)
            if not self._in_range(whole):
                raise self._fail(name, value)
            return whole
        try:
            real = float(value)
        except (OverflowError, ValueError, TypeError):
            raise self._fail(name, value) from None
        if math.isnan(real) or (self.finite and math.isinf(real)) or not self._in_range(real):
            raise self._fail(name, value)
        return real

    def _in_range(self, value: float) -> bool:
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return False
        return True


def number(
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
    finite: bool = True,
    error: type[InvalidArgumentError] = InvalidArgumentError,
) -> Number:
    """A :class:`Number` check; counts get ``high=MAX_COUNT`` unless told otherwise.

    Parameters
    ----------
    low, high
        The bounds; ``None`` for none.
    low_open, high_open
        Whether the bound itself is excluded.
    integer
        Accept only :class:`numbers.Integral` values and return an ``int``.
    finite
        Refuse infinities (NaN is always refused).
    error
        The :class:`~speechbandit.errors.InvalidArgumentError` subclass to raise.
    """
    if integer and high is None:
        high = MAX_COUNT
    return Number(low, high, low_open, high_open, integer, finite, error)


def check_text(name: str, value: object, *, empty: bool = False) -> str:
    """``value`` as a string; an empty (or all-blank) one only when ``empty``."""
    if not isinstance(value, str) or (not empty and not value.strip()):
        raise InvalidArgumentError(
            f"{name!r} must be a {'' if empty else 'non-empty '}string, got {value!r}"
        )
    return value


def check_flag(name: str, value: object) -> bool:
    """``value`` if it is a :class:`bool` (not 0 or 1, not a string)."""
    if not isinstance(value, bool):
        raise InvalidArgumentError(f"{name!r} must be true or false, got {value!r}")
    return value


T = TypeVar("T")


def check_choice(
    name: str,
    value: object,
    choices: Collection[T],
    *,
    error: Callable[[str], Exception] = InvalidArgumentError,
) -> T:
    """``value`` if it is one of ``choices``; the error lists them."""
    try:
        ok = value in choices
    except TypeError:  # unhashable
        ok = False
    if not ok:
        listed = ", ".join(repr(c) for c in choices)
        raise error(f"{name!r} must be one of {listed}, got {value!r}")
    return value  # type: ignore[return-value]


def _show(bound: float) -> str:
    return str(int(bound)) if float(bound).is_integer() and abs(bound) < 1e15 else repr(bound)
