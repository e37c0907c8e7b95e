"""Arms: what the robot can choose between.

An arm is any hashable value with a ``name``; the field study's arms are
:class:`SpeechArm` values, one per speech rate x verbosity.

Examples
--------
>>> from speechbandit import SPEECH_ARMS, arm_grid, find_arm
>>> [arm.name for arm in SPEECH_ARMS]
['SC', 'SD', 'NC', 'ND', 'FC', 'FD']
>>> find_arm(SPEECH_ARMS, "ND")
SpeechArm(rate='normal', verbosity='detailed', name='ND')
>>> [arm.name for arm in arm_grid(["slow", "normal"], ["concise", "medium", "detailed"])]
['SC', 'SM', 'SD', 'NC', 'NM', 'ND']
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, Final, Protocol, runtime_checkable

import attrs

from .errors import InvalidArgumentError, StateFormatError, UnknownArmError

__all__ = [
    "RATES",
    "SPEECH_ARMS",
    "VERBOSITIES",
    "Arm",
    "NamedArm",
    "SpeechArm",
    "arm_from_dict",
    "arm_grid",
    "arm_to_dict",
    "check_arms",
    "find_arm",
]

#: The field study's speech rates, slowest first.
RATES: Final = ("slow", "normal", "fast")
#: The field study's verbosity levels, shortest first.
VERBOSITIES: Final = ("concise", "detailed")


@runtime_checkable
class Arm(Protocol):
    """What a policy chooses: a hashable value with a unique ``name``.

    Two arms of one policy must have different names; names are what logs,
    tables and serialised policies record.
    """

    @property
    def name(self) -> str:
        """The arm's unique, human-readable name (``"SC"``, say)."""
        ...

    def __hash__(self) -> int: ...


def _check_level(kind: str) -> Any:
    def check(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
        if not isinstance(value, str) or not value.strip():
            raise InvalidArgumentError(f"{kind} must be a non-empty string, got {value!r}")

    return check


def _initials(arm: SpeechArm) -> str:
    # Runs before the validators: bad levels give "" here and are reported there.
    rate, verbosity = arm.rate, arm.verbosity
    if not isinstance(rate, str) or not isinstance(verbosity, str):
        return ""
    return (rate.strip()[:1] + verbosity.strip()[:1]).upper()


@attrs.frozen(cache_hash=True)
class SpeechArm:
    """A speech style: a speaking rate and a verbosity level.

    Parameters
    ----------
    rate : str
        The speaking rate level; the study used ``"slow"``, ``"normal"`` and
        ``"fast"`` (:data:`RATES`). Adapters map the level to a TTS rate.
    verbosity : str
        How much the robot says; the study used ``"concise"`` and
        ``"detailed"`` (:data:`VERBOSITIES`). Adapters map it to an LLM prompt.
    name : str, optional
        Defaults to the initials of rate and verbosity (``"SC"``).
    """

    rate: str = attrs.field(validator=_check_level("rate"))
    verbosity: str = attrs.field(validator=_check_level("verbosity"))
    name: str = attrs.field(
        default=attrs.Factory(_initials, takes_self=True),
        validator=_check_level("name"),
    )


@attrs.frozen(cache_hash=True)
class NamedArm:
    """An arm that is only a name, for designs that are not speech styles.

    Examples
    --------
    >>> NamedArm("greeting-A").name
    'greeting-A'
    """

    name: str = attrs.field(validator=_check_level("name"))


#: The paper's six arms, in its order: SC, SD, NC, ND, FC, FD.
SPEECH_ARMS: Final[tuple[SpeechArm, ...]] = tuple(
    SpeechArm(rate, verbosity) for rate in RATES for verbosity in VERBOSITIES
)


def arm_grid(rates: Iterable[str], verbosities: Iterable[str]) -> tuple[SpeechArm, ...]:
    """Every combination of ``rates`` x ``verbosities``, rate-major.

    Names are the initials (``"SC"``) when those are unique across the grid,
    otherwise ``"<rate>-<verbosity>"``.

    Examples
    --------
    >>> [a.name for a in arm_grid(["slow", "slower"], ["concise"])]
    ['slow-concise', 'slower-concise']
    """
    rate_list, verbosity_list = list(rates), list(verbosities)
    for kind, levels in (("rates", rate_list), ("verbosities", verbosity_list)):
        if not levels:
            raise InvalidArgumentError(f"arm_grid needs at least one level in {kind}")
        if len(set(levels)) != len(levels):
            raise InvalidArgumentError(f"arm_grid {kind} repeat a level: {levels!r}")
    grid = [SpeechArm(r, v) for r in rate_list for v in verbosity_list]
    if len({arm.name for arm in grid}) != len(grid):
        grid = [SpeechArm(r, v, name=f"{r}-{v}") for r in rate_list for v in verbosity_list]
    return tuple(grid)


def check_arms(arms: Iterable[Arm]) -> tuple[Arm, ...]:
    """Validate a set of arms: at least one, each an :class:`Arm`, names unique."""
    if isinstance(arms, (str, bytes)) or not isinstance(arms, Iterable):
        raise InvalidArgumentError(f"arms must be an iterable of arms, got {arms!r}")
    result = tuple(arms)
    if not result:
        raise InvalidArgumentError("a policy needs at least one arm")
    seen: set[str] = set()
    for arm in result:
        name = getattr(arm, "name", None)
        if not isinstance(name, str) or not name:
            raise InvalidArgumentError(f"{arm!r} is not an arm: it has no string name")
        if name in seen:
            raise InvalidArgumentError(f"two arms are named {name!r}; arm names must be unique")
        seen.add(name)
    return result


def find_arm(arms: Iterable[Arm], name: str) -> Arm:
    """The arm of ``arms`` called ``name``; :class:`UnknownArmError` if none is."""
    known = list(arms)
    for arm in known:
        if arm.name == name:
            return arm
    raise UnknownArmError(
        f"no arm is named {name!r}; the arms are {', '.join(a.name for a in known)}"
    )


def arm_to_dict(arm: Arm) -> dict[str, str]:
    """A JSON-ready description of a :class:`SpeechArm` or :class:`NamedArm`."""
    if isinstance(arm, SpeechArm):
        return {"type": "speech", "name": arm.name, "rate": arm.rate, "verbosity": arm.verbosity}
    if isinstance(arm, NamedArm):
        return {"type": "named", "name": arm.name}
    raise InvalidArgumentError(
        f"cannot serialise arm {arm!r}: only SpeechArm and NamedArm have a stored form"
    )


def arm_from_dict(data: Mapping[str, Any]) -> SpeechArm | NamedArm:
    """Rebuild an arm written by :func:`arm_to_dict`."""
    if not isinstance(data, Mapping):
        raise StateFormatError(f"a stored arm must be a mapping, got {data!r}")
    kind = data.get("type")
    try:
        if kind == "speech":
            return SpeechArm(data["rate"], data["verbosity"], name=data["name"])
        if kind == "named":
            return NamedArm(data["name"])
    except (KeyError, InvalidArgumentError) as exc:
        raise StateFormatError(f"malformed stored arm {dict(data)!r}: {exc}") from exc
    raise StateFormatError(f"unknown stored arm type {kind!r} in {dict(data)!r}")
