"""The policy registry: every policy kind, found by its name.

A policy class with a ``kind`` of its own registers itself when it is defined
(:class:`Registered`'s ``__init_subclass__``); :func:`register_policy` does it
explicitly, for a class that does not subclass a speechbandit policy (or from
an entry point of your own). Everything that lists kinds reads
:func:`policy_kinds`: :func:`~speechbandit.policy_from_dict`, robot.toml's
``[policy] kind``, the CLI's choices, ``simulate`` and ``sweep``.
"""

from __future__ import annotations

import importlib
import inspect
import re
from typing import Any, ClassVar, Final, TypeVar

import attrs

from ..errors import InvalidArgumentError

__all__ = [
    "PolicyTags",
    "Registered",
    "init_parameters",
    "legacy_kinds",
    "policy_kinds",
    "policy_tags",
    "register_policy",
    "registered_kinds",
]

T = TypeVar("T", bound=type)

#: kebab-case, as docs/conventions.md asks: "thompson", "cold-start", "my-ts".
_KIND: Final = re.compile(r"[a-z][a-z0-9]*(-[a-z0-9]+)*")

_KINDS: dict[str, type] = {}
_LEGACY: dict[str, str] = {}

#: Kinds whose class lives outside the core (the robot wing): the core never imports
#: that module, the registry does on the first look-up, and the class registers itself.
_ELSEWHERE: Final = {"fleet": "speechbandit.fleet.policy"}


def register_policy(cls: T) -> T:
    """Register ``cls`` under its ``kind``, so stores, robot.toml and the simulator find it.

    A subclass of a speechbandit policy with a ``kind`` of its own is
    registered when it is defined; call this for any other class (it must
    have a ``kind`` and, to be stored, ``from_dict``). Registering the same
    class again is harmless; a second class under a kind already taken is
    refused (a class redefined in its own module, as a reloaded module does,
    replaces the old one).

    Returns ``cls``, so it works as a class decorator.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, ThompsonSampling, policy_kinds
    >>> class ForgetfulTS(ThompsonSampling):
    ...     kind = "docstring-forgetful-ts"
    >>> policy_kinds()["docstring-forgetful-ts"] is ForgetfulTS
    True
    """
    if not isinstance(cls, type):
        raise InvalidArgumentError(f"register_policy takes a class, got {cls!r}")
    kind = getattr(cls, "kind", None)
    if not isinstance(kind, str) or not _KIND.fullmatch(kind):
        raise InvalidArgumentError(
            f"{cls.__qualname__}.kind must be a kebab-case name like 'my-thompson', got {kind!r}"
        )
    existing = _KINDS.get(kind)
    if existing is not None and existing is not cls and not _same_definition(existing, cls):
        raise InvalidArgumentError(
            f"policy kind {kind!r} is already registered by "
            f"{existing.__module__}.{existing.__qualname__}; give "
            f"{cls.__module__}.{cls.__qualname__} a kind of its own (class attribute kind = ...)"
        )
    _KINDS[kind] = cls
    for alias in cls.__dict__.get("stored_aliases", ()):
        _LEGACY[alias] = kind
    return cls


def _same_definition(old: type, new: type) -> bool:
    """Whether ``new`` is ``old`` defined again (a reloaded module, a re-run cell)."""
    return (old.__module__, old.__qualname__) == (new.__module__, new.__qualname__)


def policy_kinds() -> dict[str, type]:
    """Every registered policy kind and its class, by kind (sorted).

    Examples
    --------
    >>> from speechbandit import policy_kinds
    >>> policy_kinds()["thompson"].__name__
    'ThompsonSampling'
    >>> "fleet" in policy_kinds()
    True
    """
    for kind in _ELSEWHERE:
        find_kind(kind)
    return dict(sorted(_KINDS.items()))


def registered_kinds() -> dict[str, type]:
    """The kinds registered so far (sorted), without importing the wings' modules."""
    return dict(sorted(_KINDS.items()))


def find_kind(kind: str) -> type | None:
    """The class registered under ``kind`` (or an old stored name of it), or None."""
    kind = _LEGACY.get(kind, kind)
    found = _KINDS.get(kind)
    if found is None and kind in _ELSEWHERE:
        importlib.import_module(_ELSEWHERE[kind])
        found = _KINDS.get(kind)
    return found


def legacy_kinds() -> dict[str, str]:
    """The stored names of stores written before kinds were kebab-case, and their kinds."""
    return dict(_LEGACY)


@attrs.frozen(kw_only=True)
class PolicyTags:
    """What a policy class declares it can do (the kit, robot.toml and the simulator read it).

    A class declares them as ``__policy_tags__ = PolicyTags(...)`` (a subclass
    inherits its base's); :func:`policy_tags` reads them.

    Parameters
    ----------
    contextual : bool
        It chooses by context and is built with a ``spec`` (a
        :class:`~speechbandit.context.ContextSpec`).
    stored_form : bool
        It is a :class:`~speechbandit.PersistentPolicy` with ``from_dict``: it can be
        stored, restored, and have arms added and removed.
    bayesian : bool
        It keeps a Beta posterior per arm (:class:`~speechbandit.BayesianPolicy`).
    beta_update : bool
        Its update is the field study's Beta rule, whose ``forgetting`` (and
        ``discount``, ``half_life``) its ``config()`` states: the conjugate,
        forgetting and half-life laws apply.
    forgetting : bool
        It takes a ``forgetting`` factor (robot.toml's ``[policy] forgetting``, the
        sweep's forgetting axis).
    wraps : bool
        It wraps another policy (its ``.policy``), so it cannot be built from arms
        alone; the update laws look at the wrapped policy.
    """

    contextual: bool = False
    stored_form: bool = True
    bayesian: bool = False
    beta_update: bool = False
    forgetting: bool = False
    wraps: bool = False


def policy_tags(policy: object) -> PolicyTags:
    """The :class:`PolicyTags` a policy (or policy class) declares.

    A class that declares none gets the tags its protocols imply: a stored
    form if it is a :class:`~speechbandit.PersistentPolicy` with ``from_dict``,
    Bayesian if it is a :class:`~speechbandit.BayesianPolicy`, and nothing more.
    """
    cls = policy if isinstance(policy, type) else type(policy)
    declared = getattr(cls, "__policy_tags__", None)
    if isinstance(declared, PolicyTags):
        return declared
    if declared is not None:
        raise InvalidArgumentError(
            f"{cls.__qualname__}.__policy_tags__ must be a PolicyTags, got {declared!r}"
        )
    from ..protocols import BayesianPolicy, PersistentPolicy

    if isinstance(policy, type):
        persistent = all(
            callable(getattr(cls, m, None)) for m in ("to_dict", "config", "add_arm", "remove_arm")
        )
        bayesian = all(callable(getattr(cls, m, None)) for m in ("posterior", "posteriors"))
    else:
        persistent = isinstance(policy, PersistentPolicy)
        bayesian = isinstance(policy, BayesianPolicy)
    return PolicyTags(
        stored_form=persistent and callable(getattr(cls, "from_dict", None)), bayesian=bayesian
    )


def init_parameters(cls: type) -> tuple[str, ...]:
    """The names of ``cls.__init__``'s parameters that configure it (not self, seed, ``*args``)."""
    names = []
    init = cls.__dict__.get("__init__") or next(
        vars(base)["__init__"] for base in cls.__mro__ if "__init__" in vars(base)
    )
    for name, parameter in inspect.signature(init).parameters.items():
        if name in ("self", "seed") or parameter.kind in (
            inspect.Parameter.VAR_POSITIONAL,
            inspect.Parameter.VAR_KEYWORD,
        ):
            continue
        names.append(name)
    return tuple(names)


class Registered:
    """A base that registers every subclass declaring a ``kind`` of its own."""

    #: The policy's kind: its name in the stored form, the simulator, robot.toml and the CLI.
    kind: ClassVar[str]
    #: Names this kind was stored under before kinds were kebab-case (the class names).
    stored_aliases: ClassVar[tuple[str, ...]] = ()
    #: What the class can do (see :class:`PolicyTags`).
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in cls.__dict__:
            register_policy(cls)
