"""What the operator sees of the next visitor, set on the status page: a context source.

The robot asks a ``ContextSource`` for the visitor's context when they approach
(``context(None)``) and again with their first utterance, before it chooses
how to speak. :class:`OperatorContext` answers with what a person at the
console can see and sets on the operator page (``/status``): whether there
is a crowd around the robot and whether the visitor came alone or in a
group, coded as the paper codes them (the first level is the baseline).

Values stay set until the operator changes or clears them (a crowd lasts
longer than one visitor); a variable never set, or cleared, is simply absent
from the context, which the policy treats as unknown.

Examples
--------
>>> source = OperatorContext()
>>> source.context()
{}
>>> source.set(crowd="yes", group="single")
{'crowd': 'yes', 'group': 'single'}
>>> source.context("where is the station?")
{'crowd': 'yes', 'group': 'single'}
>>> source.set(crowd=None)  # cleared: unknown again
{'group': 'single'}
>>> source.set(group="pair")
Traceback (most recent call last):
...
speechbandit.errors.InvalidArgumentError: 'group' must be one of 'group', 'single', got 'pair'
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from typing import Final

from ..checks import check_choice, check_text
from ..errors import InvalidArgumentError

__all__ = ["OPERATOR_VARIABLES", "OperatorContext"]

#: What a person can see of a visitor, with the paper's levels (baseline first).
OPERATOR_VARIABLES: Final[Mapping[str, tuple[str, ...]]] = {
    "crowd": ("no", "yes"),
    "group": ("group", "single"),
}


class OperatorContext:
    """A ``ContextSource`` whose values the operator sets; thread-safe.

    Parameters
    ----------
    variables : mapping of str to sequence of str, optional
        The variables the operator may set and their levels;
        :data:`OPERATOR_VARIABLES` (``crowd``: no/yes, ``group``: group/single)
        by default.
    """

    def __init__(self, variables: Mapping[str, Sequence[str]] | None = None) -> None:
        chosen = OPERATOR_VARIABLES if variables is None else variables
        if not isinstance(chosen, Mapping) or not chosen:
            raise InvalidArgumentError(
                f"variables must be a non-empty mapping of levels, got {chosen!r}"
            )
        checked: dict[str, tuple[str, ...]] = {}
        for name, levels in chosen.items():
            check_text("a context variable", name)
            if isinstance(levels, str) or not isinstance(levels, Sequence) or len(levels) < 2:
                raise InvalidArgumentError(
                    f"the levels of {name!r} must be a sequence of two or more names, "
                    f"got {levels!r}"
                )
            checked[name] = tuple(check_text(f"a level of {name!r}", level) for level in levels)
        self._variables = checked
        self._values: dict[str, str] = {}
        self._lock = threading.Lock()

    @property
    def variables(self) -> dict[str, tuple[str, ...]]:
        """Each variable the operator may set, with its levels."""
        return dict(self._variables)

    def set(self, **values: str | None) -> dict[str, str]:
        """Set (a level) or clear (None) some variables; returns what is now known.

        Every value is checked before any is stored: a refused call changes nothing.
        """
        checked: dict[str, str | None] = {}
        for name, value in values.items():
            check_choice("a context variable", name, self._variables)
            checked[name] = (
                None if value is None else check_choice(name, value, self._variables[name])
            )
        with self._lock:
            for name, level in checked.items():
                if level is None:
                    self._values.pop(name, None)
                else:
                    self._values[name] = level
            return dict(self._values)

    def clear(self) -> None:
        """Forget every value: the next visitor's context is unknown."""
        with self._lock:
            self._values.clear()

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """The values set now (the utterance is not used: the operator sees, not hears)."""
        with self._lock:
            return dict(self._values)

    def __repr__(self) -> str:
        return f"OperatorContext({self.context()!r})"
