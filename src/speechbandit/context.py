"""Context: what the robot knows about the visitor in front of it, and how policies read it.

A :class:`ContextSpec` declares the context variables a contextual policy
learns from. A *categorical* variable has levels, the first one the baseline
(as a GLM codes it); a *continuous* one is a number (a people count, a noise
level), centred and scaled. :data:`PAPER_CONTEXT` is the field study's coding:

=================  ==============================================
variable           levels (baseline first)
=================  ==============================================
``crowd``          ``no``, ``yes``
``group``          ``group``, ``single``
``ask_direction``  ``no``, ``yes``
``motivation``     ``function``, ``experiment``, ``curiosity``, ``education``
=================  ==============================================

A context is a mapping of variable to level (or number). ``True`` and
``False`` stand for ``"yes"`` and ``"no"`` of a variable whose levels are
exactly ``("no", "yes")`` (the simulator's environments use booleans). A
variable the robot does not know at decision time is *missing*: left out of
the mapping, or given as ``None``. A variable the spec does not declare, or a
level it does not list, is a :class:`~speechbandit.errors.ContextError`
naming both.

Encoding. :meth:`ContextSpec.encode` gives the per-arm design row of the
paper's GLM: an intercept, then one indicator per non-baseline level and one
column per continuous variable (``(value - center) / scale``). A policy with
one model per arm over these columns is the GLM ``outcome ~ arm + context +
arm:context`` with the paper's baselines; :meth:`ContextSpec.design` writes the
same row in the GLM's own columns (arm dummies, main effects, arm x level).

Missing variables. :meth:`ContextSpec.encode` fills a missing variable's
columns with ``fill`` (by default each level's share under a uniform mix, 0
for a continuous variable): the expected design row, which averages the
linear predictor over the variable. The logistic and LinUCB policies pass the
shares of the levels among the visitors they have learnt from (so they
*marginalise* over what they do not know); stratified Thompson sampling
instead merges the strata that agree with what it knows.

:class:`ContextSource` is how a robot learns the context;
:class:`AskDirectionDetector` is a source that needs no hardware: it reads the
visitor's first utterance and says whether it asks the way.

Examples
--------
>>> from speechbandit.context import PAPER_CONTEXT
>>> PAPER_CONTEXT.columns
('intercept', 'crowd=yes', 'group=single', 'ask_direction=yes', 'motivation=experiment', \
'motivation=curiosity', 'motivation=education')
>>> PAPER_CONTEXT.encode({"crowd": True, "group": "single", "ask_direction": "no",
...                       "motivation": "education"}).tolist()
[1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0]
>>> PAPER_CONTEXT.encode({"crowd": "no"}).tolist()  # the rest missing: uniform shares
[1.0, 0.0, 0.5, 0.5, 0.25, 0.25, 0.25]
>>> PAPER_CONTEXT.check({"mood": "happy"})
Traceback (most recent call last):
...
speechbandit.errors.ContextError: unknown context variable 'mood' (level 'happy'); \
the variables are crowd, group, ask_direction, motivation
"""

from __future__ import annotations

import math
import numbers
import re
import reprlib
import unicodedata
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Final, Protocol, runtime_checkable

import attrs
import numpy as np
import numpy.typing as npt

from .checks import check_text, number
from .errors import ContextError, InvalidArgumentError, StateFormatError

__all__ = [
    "PAPER_CONTEXT",
    "AskDirectionDetector",
    "Categorical",
    "ContextSource",
    "ContextSpec",
    "Continuous",
]

FloatArray = npt.NDArray[np.float64]
Level = str | float

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_YES_NO: Final = ("no", "yes")


@runtime_checkable
class ContextSource(Protocol):
    """Where a robot's context comes from (an operator, a detector, a sensor)."""

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """The context known now: called with None when a visitor approaches, and again with the
        visitor's first utterance (before the speech style is chosen)."""
        ...


def _check_name(name: object, what: str) -> str:
    if not isinstance(name, str) or not _NAME.match(name):
        raise InvalidArgumentError(
            f"{what} must be a name of letters, digits and '_' (not starting with a digit), "
            f"got {name!r}"
        )
    return name


def _as_levels(levels: Iterable[str]) -> tuple[str, ...]:
    if isinstance(levels, (str, bytes)) or not isinstance(levels, Iterable):
        raise InvalidArgumentError(f"levels must be a sequence of names, got {levels!r}")
    return tuple(levels)


@attrs.frozen
class Categorical:
    """A variable with named levels; the first level is the baseline.

    Examples
    --------
    >>> Categorical("group", ("group", "single")).baseline
    'group'
    """

    name: str
    levels: tuple[str, ...] = attrs.field(converter=_as_levels)

    def __attrs_post_init__(self) -> None:
        _check_name(self.name, "a context variable's name")
        if len(self.levels) < 2:
            raise InvalidArgumentError(
                f"categorical variable {self.name!r} needs at least two levels, got {self.levels!r}"
            )
        for level in self.levels:
            check_text(f"a level of {self.name!r}", level)
            if "=" in level or ":" in level:
                raise InvalidArgumentError(
                    f"level {level!r} of {self.name!r} may not contain '=' or ':'"
                )
        if len(set(self.levels)) != len(self.levels):
            raise InvalidArgumentError(f"variable {self.name!r} repeats a level: {self.levels!r}")

    @property
    def baseline(self) -> str:
        """The reference level (coded 0 in every column)."""
        return self.levels[0]

    @property
    def columns(self) -> tuple[str, ...]:
        """One column per non-baseline level, named ``variable=level``."""
        return tuple(f"{self.name}={level}" for level in self.levels[1:])


_REAL = number()
_SCALE = number(low=0.0, low_open=True)


#: The default range of a continuous variable after scaling: ``|(value - center) / scale|``
#: at most this (so no design row can overflow a policy's state).
DEFAULT_BOUND: Final = 1e6


def _optional_real(value: object) -> float | None:
    return None if value is None else float(value)  # type: ignore[arg-type]


@attrs.frozen
class Continuous:
    """A numeric variable, encoded as ``(value - center) / scale``, within a declared range.

    ``low`` and ``high`` bound the raw value (inclusive); by default the
    scaled value must lie within ``±1e6`` (:data:`DEFAULT_BOUND`). A value
    outside is a :class:`~speechbandit.errors.ContextError`, before any policy
    sees it.

    Examples
    --------
    >>> Continuous("people", center=2.0, scale=4.0).columns
    ('people',)
    >>> Continuous("people", low=0, high=50).range
    (0.0, 50.0)
    """

    name: str
    center: float = attrs.field(default=0.0, converter=float)
    scale: float = attrs.field(default=1.0, converter=float)
    low: float | None = attrs.field(default=None, converter=_optional_real, kw_only=True)
    high: float | None = attrs.field(default=None, converter=_optional_real, kw_only=True)

    def __attrs_post_init__(self) -> None:
        _check_name(self.name, "a context variable's name")
        _REAL("center", self.center)
        _SCALE("scale", self.scale)
        low, high = self.range
        _REAL("low", low)
        _REAL("high", high)
        if not low <= high:
            raise InvalidArgumentError(
                f"continuous variable {self.name!r} needs low <= high, got {low!r} > {high!r}"
            )
        if max(abs(low - self.center), abs(high - self.center)) / self.scale > 1e12:
            raise InvalidArgumentError(
                f"continuous variable {self.name!r}: its range scales beyond ±1e12"
            )

    @property
    def range(self) -> tuple[float, float]:
        """The smallest and largest raw value taken (inclusive)."""
        reach = DEFAULT_BOUND * self.scale
        low = self.center - reach if self.low is None else self.low
        high = self.center + reach if self.high is None else self.high
        return low, high

    @property
    def columns(self) -> tuple[str, ...]:
        """The one column of the variable, named after it."""
        return (self.name,)


Variable = Categorical | Continuous


class ContextSpec:
    """The context variables a policy learns from, their levels and their encoding.

    Parameters
    ----------
    variables : mapping or iterable
        Either a mapping of name to a sequence of levels (categorical, the
        first the baseline) or to a :class:`Continuous`, or an iterable of
        :class:`Categorical` and :class:`Continuous`.

    Examples
    --------
    >>> spec = ContextSpec({"crowd": ("no", "yes"), "people": Continuous("people", scale=5)})
    >>> spec.check({"crowd": True, "people": 3})
    {'crowd': 'yes', 'people': 3.0}
    >>> spec.encode({"crowd": "yes", "people": 10}).tolist()
    [1.0, 1.0, 2.0]
    >>> spec.check({"crowd": "maybe"})
    Traceback (most recent call last):
    ...
    speechbandit.errors.ContextError: context variable 'crowd' has no level 'maybe'; \
its levels are no, yes
    """

    def __init__(self, variables: Mapping[str, Any] | Iterable[Variable]) -> None:
        items: list[Variable] = []
        if isinstance(variables, Mapping):
            for name, levels in variables.items():
                if isinstance(levels, Continuous):
                    if levels.name != name:
                        levels = Continuous(name, levels.center, levels.scale)
                    items.append(levels)
                elif isinstance(levels, Categorical):
                    items.append(Categorical(name, levels.levels))
                elif isinstance(levels, Sequence) and not isinstance(levels, (str, bytes)):
                    items.append(Categorical(name, tuple(levels)))
                else:
                    raise InvalidArgumentError(
                        f"variable {name!r} must be given its levels (a sequence) or a "
                        f"Continuous, got {levels!r}"
                    )
        elif isinstance(variables, Iterable) and not isinstance(variables, (str, bytes)):
            for item in variables:
                if not isinstance(item, (Categorical, Continuous)):
                    raise InvalidArgumentError(
                        f"a context variable must be a Categorical or a Continuous, got {item!r}"
                    )
                items.append(item)
        else:
            raise InvalidArgumentError(
                f"variables must be a mapping or an iterable of variables, got {variables!r}"
            )
        if not items:
            raise InvalidArgumentError("a ContextSpec needs at least one variable")
        names = [v.name for v in items]
        if len(set(names)) != len(names):
            raise InvalidArgumentError(f"a ContextSpec repeats a variable: {names!r}")
        self._variables: tuple[Variable, ...] = tuple(items)
        self._by_name = {v.name: v for v in items}
        columns: list[str] = ["intercept"]
        # Per variable: (name, first column, level -> column offset or None for
        # the baseline, is_continuous, center, scale).
        self._plan: list[tuple[str, int, dict[Any, int], bool, float, float]] = []
        self._ranges: dict[str, tuple[float, float]] = {}
        default_fill: list[float] = [1.0]
        for v in items:
            start = len(columns)
            if isinstance(v, Categorical):
                lookup: dict[Any, int] = {level: i for i, level in enumerate(v.levels)}
                self._plan.append((v.name, start, lookup, False, 0.0, 1.0))
                default_fill.extend([1.0 / len(v.levels)] * (len(v.levels) - 1))
            else:
                self._plan.append((v.name, start, {}, True, v.center, v.scale))
                self._ranges[v.name] = v.range
                default_fill.append(0.0)
            columns.extend(v.columns)
        self._columns = tuple(columns)
        self._default_fill = np.array(default_fill)
        self._default_fill.setflags(write=False)
        # Per column: the variable it belongs to (the intercept to none).
        owner = [-1]
        for j, v in enumerate(items):
            owner.extend([j] * len(v.columns))
        self._owner = owner

    # -- what it declares ----------------------------------------------------

    def __repr__(self) -> str:
        parts = []
        for v in self._variables:
            if isinstance(v, Categorical):
                parts.append(f"{v.name}={'/'.join(v.levels)}")
            else:
                parts.append(f"{v.name}=continuous")
        return f"ContextSpec({', '.join(parts)})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ContextSpec) and self._variables == other._variables

    def __hash__(self) -> int:
        return hash(self._variables)

    @property
    def variables(self) -> tuple[Variable, ...]:
        """The variables, in order."""
        return self._variables

    @property
    def names(self) -> tuple[str, ...]:
        """The variables' names, in order."""
        return tuple(v.name for v in self._variables)

    def variable(self, name: str) -> Variable:
        """The variable called ``name``."""
        try:
            return self._by_name[name]
        except (KeyError, TypeError):
            raise ContextError(
                f"unknown context variable {name!r}; the variables are {', '.join(self.names)}"
            ) from None

    def levels(self, name: str) -> tuple[str, ...]:
        """The levels of the categorical variable ``name``, baseline first."""
        v = self.variable(name)
        if not isinstance(v, Categorical):
            raise ContextError(f"context variable {name!r} is continuous: it has no levels")
        return v.levels

    @property
    def columns(self) -> tuple[str, ...]:
        """The per-arm design columns: ``intercept``, then each variable's columns."""
        return self._columns

    @property
    def dimension(self) -> int:
        """The number of per-arm design columns."""
        return len(self._columns)

    @property
    def column_owner(self) -> tuple[int, ...]:
        """For each column, the index of its variable (-1 for the intercept)."""
        return tuple(self._owner)

    @property
    def default_fill(self) -> FloatArray:
        """What :meth:`encode` puts in a missing variable's columns by default."""
        return self._default_fill

    # -- checking and encoding ----------------------------------------------

    def _level(self, name: str, lookup: dict[Any, int], value: object) -> int:
        if isinstance(value, (bool, np.bool_)):
            if len(lookup) == 2 and "no" in lookup and "yes" in lookup:
                return lookup["yes"] if value else lookup["no"]
        elif isinstance(value, str):
            position = lookup.get(value)
            if position is not None:
                return position
        levels = ", ".join(str(level) for level in lookup)
        raise ContextError(
            f"context variable {name!r} has no level {_show(value)}; its levels are {levels}"
        )

    def _unknown(self, context: Mapping[Any, Any]) -> None:
        for key in context:
            if key not in self._by_name:
                raise ContextError(
                    f"unknown context variable {_show(key)} (level {_show(context[key])}); "
                    f"the variables are {', '.join(self.names)}"
                )

    def _number(self, name: str, value: object) -> float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ContextError(f"context variable {name!r} is a number, got {_show(value)}")
        try:
            real = float(value)
        except (OverflowError, ValueError, TypeError):
            real = math.nan
        low, high = self._ranges[name]
        if not low <= real <= high:  # NaN and the infinities fail too
            raise ContextError(
                f"context variable {name!r} must be a finite number in [{low:g}, {high:g}], "
                f"got {_show(value)}"
            )
        return real

    def check(self, context: Mapping[str, object] | None) -> dict[str, Level]:
        """The context with every known variable's level (or number) in canonical form.

        Missing variables (absent or None) are left out. An unknown variable
        or level is a :class:`~speechbandit.errors.ContextError` naming both.
        """
        if context is None:
            return {}
        if not isinstance(context, Mapping):
            raise ContextError(
                f"a context must be a mapping of variable to level, got {_show(context)}"
            )
        self._unknown(context)
        result: dict[str, Level] = {}
        for name, _, lookup, continuous, _, _ in self._plan:
            value = context.get(name)
            if value is None:
                continue
            if continuous:
                result[name] = self._number(name, value)
            else:
                result[name] = str(list(lookup)[self._level(name, lookup, value)])
        return result

    def level_indices(self, context: Mapping[str, object] | None) -> list[int | None]:
        """Per variable, the index of the context's level (None if missing or continuous)."""
        if context is None:
            return [None] * len(self._plan)
        if not isinstance(context, Mapping):
            raise ContextError(
                f"a context must be a mapping of variable to level, got {_show(context)}"
            )
        self._unknown(context)
        indices: list[int | None] = []
        for name, _, lookup, continuous, _, _ in self._plan:
            value = context.get(name)
            if value is None:
                indices.append(None)
            elif continuous:
                self._number(name, value)
                indices.append(None)
            else:
                indices.append(self._level(name, lookup, value))
        return indices

    def encode_known(self, context: Mapping[str, object] | None) -> tuple[list[float], list[bool]]:
        """The design row with 0 in missing columns, and which columns are known.

        The intercept is always known. Policies use this to keep the shares
        of levels they have seen (see :meth:`encode`'s ``fill``).
        """
        row = [0.0] * len(self._columns)
        known = [False] * len(self._columns)
        row[0], known[0] = 1.0, True
        if context is None:
            return row, known
        if not isinstance(context, Mapping):
            raise ContextError(
                f"a context must be a mapping of variable to level, got {_show(context)}"
            )
        if len(context) > len(self._plan):
            self._unknown(context)
        seen = 0
        for name, start, lookup, continuous, center, scale in self._plan:
            value = context.get(name)
            if value is None:
                if name in context:
                    seen += 1
                continue
            seen += 1
            if continuous:
                row[start] = (self._number(name, value) - center) / scale
                known[start] = True
                continue
            level = lookup.get(value) if type(value) is str else None
            if level is None:
                level = self._level(name, lookup, value)
            width = len(lookup) - 1
            known[start : start + width] = [True] * width
            if level:
                row[start + level - 1] = 1.0
        if seen != len(context):
            self._unknown(context)
        return row, known

    def encode(
        self, context: Mapping[str, object] | None, *, fill: npt.ArrayLike | None = None
    ) -> FloatArray:
        """The per-arm design row of ``context`` (see :attr:`columns`).

        Parameters
        ----------
        context : mapping or None
            Variable -> level or number; missing variables may be left out.
        fill : array of shape (dimension,), optional
            The values of a missing variable's columns (only those entries are
            read); by default :attr:`default_fill` (uniform level shares, 0
            for a continuous variable).
        """
        row, known = self.encode_known(context)
        values = np.array(row)
        if not all(known):
            source = self._default_fill if fill is None else np.asarray(fill, dtype=np.float64)
            if source.shape != (len(self._columns),):
                raise InvalidArgumentError(
                    f"fill must have shape ({len(self._columns)},), got {source.shape}"
                )
            mask = ~np.array(known)
            values[mask] = source[mask]
        return values

    def glm_columns(self, arms: Sequence[object]) -> tuple[str, ...]:
        """The paper's GLM columns for ``arms`` (first arm the baseline).

        ``(Intercept)``, one dummy per non-baseline arm, the context's main
        effects, then ``arm:column`` for every non-baseline arm and context
        column (the GLM's ``arm + context + arm:context``).
        """
        names = _arm_names(arms)
        context_columns = self._columns[1:]
        return (
            ("(Intercept)",)
            + tuple(names[1:])
            + context_columns
            + tuple(f"{a}:{c}" for a in names[1:] for c in context_columns)
        )

    def design(
        self,
        arm: object,
        context: Mapping[str, object] | None,
        arms: Sequence[object],
        *,
        fill: npt.ArrayLike | None = None,
    ) -> FloatArray:
        """One row of the paper's GLM design (:meth:`glm_columns`) for ``arm`` in ``context``.

        Examples
        --------
        >>> from speechbandit import SPEECH_ARMS
        >>> row = PAPER_CONTEXT.design("ND", {"crowd": "no", "group": "single",
        ...     "ask_direction": "no", "motivation": "function"}, SPEECH_ARMS)
        >>> columns = PAPER_CONTEXT.glm_columns(SPEECH_ARMS)
        >>> [c for c, v in zip(columns, row) if v]
        ['(Intercept)', 'ND', 'group=single', 'ND:group=single']
        """
        names = _arm_names(arms)
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if name not in names:
            raise InvalidArgumentError(f"{arm!r} is not one of the arms {', '.join(names)}")
        x = self.encode(context, fill=fill)
        c = x.size - 1
        k = len(names)
        row = np.zeros(1 + (k - 1) + c + (k - 1) * c)
        row[0] = 1.0
        row[k : k + c] = x[1:]
        position = names.index(name)
        if position:
            row[position] = 1.0
            start = k + c + (position - 1) * c
            row[start : start + c] = x[1:]
        return row

    # -- stored form --------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description (:meth:`from_dict` reads it)."""
        out: dict[str, Any] = {}
        for v in self._variables:
            if isinstance(v, Categorical):
                out[v.name] = list(v.levels)
            else:
                out[v.name] = {"center": v.center, "scale": v.scale}
                if v.low is not None:
                    out[v.name]["low"] = v.low
                if v.high is not None:
                    out[v.name]["high"] = v.high
        return {"variables": out}

    @classmethod
    def from_dict(cls, data: object) -> ContextSpec:
        """Rebuild a spec from :meth:`to_dict`."""
        variables = data.get("variables") if isinstance(data, Mapping) else None
        if not isinstance(variables, Mapping):
            raise StateFormatError(f"a stored context spec needs 'variables', got {data!r}")
        items: list[Variable] = []
        try:
            for name, value in variables.items():
                if isinstance(value, Mapping):
                    items.append(
                        Continuous(
                            name,
                            value["center"],
                            value["scale"],
                            low=value.get("low"),
                            high=value.get("high"),
                        )
                    )
                else:
                    items.append(Categorical(name, tuple(value)))
            return cls(items)
        except (KeyError, TypeError, ValueError) as exc:
            raise StateFormatError(f"malformed stored context spec {data!r}: {exc}") from exc


_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxstring, _SHOW.maxother, _SHOW.maxlong = 3, 60, 60, 40


def _show(value: object) -> str:
    """A short repr of a context value, safe for deep nesting, huge numbers and odd types."""
    try:
        return _SHOW.repr(value)
    except Exception:  # a value whose repr fails still gets an error message
        return f"<{type(value).__name__}>"


def _arm_names(arms: Sequence[object]) -> list[str]:
    names = [a if isinstance(a, str) else getattr(a, "name", None) for a in arms]
    if not names or not all(isinstance(n, str) for n in names):
        raise InvalidArgumentError(f"arms must be arms or arm names, got {arms!r}")
    return names  # type: ignore[return-value]


#: The field study's context coding (the GLM's baselines first).
PAPER_CONTEXT: Final = ContextSpec(
    {
        "crowd": _YES_NO,
        "group": ("group", "single"),
        "ask_direction": _YES_NO,
        "motivation": ("function", "experiment", "curiosity", "education"),
    }
)


# -- the ask-direction detector ------------------------------------------------

# Route questions, matched on the NFKC-normalised, lower-cased utterance.
_ENGLISH_ROUTE: Final = (
    r"\bwhere(?:'s| is| are| was| do i find| can i (?:find|get|buy)| would i find)\b",
    r"\bhow (?:do|can|should|would) (?:i|we|you) (?:get|go|walk) (?:to|there)\b",
    r"\bhow to (?:get|go) to\b",
    r"\bhow (?:far|long) is it to\b",
    r"\b(?:which|what) (?:way|floor|direction|exit|entrance)\b",
    r"\bdirections? (?:to|for)\b",
    r"\bthe way to\b",
    r"\bshow me (?:the way|where)\b",
    r"\bi(?:'m| am) (?:looking for|trying to find|lost)\b",
    r"\b(?:is|are) there (?:an?|any) [a-z' ]+ (?:near|around|nearby|close)\b",
    r"\bnearest\b",
)
_JAPANESE_ROUTE: Final = (
    "どこ",
    "何処",
    "行き方",
    "いきかた",
    "どうやって行",
    "どう行けば",
    "どう行った",
    "どちらですか",
    "どっち",
    "何階",
    "なんかい",
    "への道",
    "道を教えて",
    "場所を教えて",
    "場所はどこ",
    "案内して",
    "を探して",
    "はありますか",
    "近くに",
    "最寄り",
)
# Questions about the robot itself that mention a place word but ask no way.
_NOT_ROUTE: Final = (
    r"\bwhere (?:are|do|did) you (?:come )?from\b",
    r"\bwhere (?:were|are) you (?:made|built|born)\b",
    r"\bwhere is your\b",
    "どこから来",
    "どこで作",
    "どこの国",
    "どこ出身",
)


class AskDirectionDetector:
    """A :class:`ContextSource` that sets ``ask_direction`` from the visitor's first words.

    Called with ``None`` (a visitor approaches) it knows nothing and returns
    ``{}``; called with the first utterance it returns ``{"ask_direction":
    "yes"}`` when the utterance asks the way ("where is the toilet?", "how do
    I get to the station?", "トイレはどこですか", "駅への行き方を教えて") and
    ``{"ask_direction": "no"}`` otherwise. A blank utterance tells nothing:
    ``{}``. Questions about the robot's own origin ("where are you from?",
    "どこから来たの？") are not route questions.

    Parameters
    ----------
    variable : str
        The context variable it sets.
    levels : (str, str)
        The values for "not a route question" and "a route question".
    patterns : iterable of str
        Extra regular expressions (matched on the lower-cased, NFKC-normalised
        utterance) that mark a route question.

    Examples
    --------
    >>> detector = AskDirectionDetector()
    >>> detector.context(None)
    {}
    >>> detector.context("Excuse me, where is the food court?")
    {'ask_direction': 'yes'}
    >>> detector.context("すみません、トイレはどこですか")
    {'ask_direction': 'yes'}
    >>> detector.context("Hello! What is your name?")
    {'ask_direction': 'no'}
    """

    def __init__(
        self,
        variable: str = "ask_direction",
        levels: tuple[str, str] = _YES_NO,
        *,
        patterns: Iterable[str] = (),
    ) -> None:
        self._variable = _check_name(variable, "variable")
        if (
            not isinstance(levels, tuple)
            or len(levels) != 2
            or not all(isinstance(v, str) and v for v in levels)
        ):
            raise InvalidArgumentError(f"levels must be two non-empty strings, got {levels!r}")
        self._levels = levels
        extra = []
        for pattern in patterns:
            check_text("a pattern", pattern)
            try:
                extra.append(re.compile(pattern))
            except re.error as exc:
                raise InvalidArgumentError(f"pattern {pattern!r} is not a regex: {exc}") from exc
        self._route = [re.compile(p) for p in _ENGLISH_ROUTE] + extra
        self._japanese = _JAPANESE_ROUTE
        self._not_route = [re.compile(p) for p in _NOT_ROUTE]

    def __repr__(self) -> str:
        return f"AskDirectionDetector(variable={self._variable!r})"

    def asks_direction(self, utterance: str) -> bool:
        """Whether ``utterance`` asks the way somewhere."""
        if not isinstance(utterance, str):
            raise InvalidArgumentError(f"utterance must be a string, got {utterance!r}")
        text = unicodedata.normalize("NFKC", utterance).lower().replace("\u2019", "'")
        text = re.sub(r"\s+", " ", text)
        for pattern in self._not_route:
            text = pattern.sub(" ", text)
        if any(word in text for word in self._japanese):
            return True
        return any(pattern.search(text) for pattern in self._route)

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """``{}`` before the visitor speaks, then whether they ask the way."""
        if utterance is None:
            return {}
        if not isinstance(utterance, str):
            raise InvalidArgumentError(f"utterance must be a string or None, got {utterance!r}")
        if not utterance.strip():
            return {}
        level = self._levels[1] if self.asks_direction(utterance) else self._levels[0]
        return {self._variable: level}
