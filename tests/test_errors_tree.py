"""speechbandit.errors: one tree by cause, drawn in its docstring, and the 0.1 names as aliases."""

from __future__ import annotations

import builtins
import importlib
import inspect
import re
import warnings
from pathlib import Path

import pytest

import speechbandit
from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling, errors
from speechbandit.errors import ClosedError, InvalidArgumentError

from .public_api import public_modules

MAX_CLASSES = 30


def drawn_tree() -> dict[str, tuple[str | None, str | None]]:
    """Class name -> (drawn parent or None, built-in base in brackets or None), from the picture."""
    doc = errors.__doc__ or ""
    drawn: dict[str, tuple[str | None, str | None]] = {}
    stack: list[tuple[int, str]] = []
    for line in doc.split("::", 1)[1].splitlines()[1:]:
        if line.strip() and not line.startswith(" "):
            break  # the picture ends where the prose resumes
        match = re.match(r"^([\s|+\-]*?)([A-Z]\w+)(?: \((\w+)\))?", line)
        if not match:
            continue
        column, name = len(match.group(1)), match.group(2)
        while stack and stack[-1][0] >= column:
            stack.pop()
        drawn[name] = (stack[-1][1] if stack else None, match.group(3))
        stack.append((column, name))
    return drawn


def public_exception_classes() -> dict[type[BaseException], str]:
    """Every exception or warning class a public module offers under a public name."""
    found: dict[type[BaseException], str] = {}
    for module in public_modules():
        for name, value in vars(module).items():
            if (
                not name.startswith("_")
                and inspect.isclass(value)
                and issubclass(value, BaseException)
                and value.__module__.startswith("speechbandit")
                and not value.__name__.startswith("_")
            ):
                found.setdefault(value, f"{module.__name__}.{name}")
    return found


@pytest.mark.slow  # imports every module of the package
def test_every_public_exception_class_is_drawn_in_the_tree() -> None:
    """A class a public module offers but the tree in speechbandit.errors leaves out fails."""
    drawn = drawn_tree()
    undrawn = sorted(
        where for cls, where in public_exception_classes().items() if cls.__name__ not in drawn
    )
    assert not undrawn, f"draw these in speechbandit.errors' docstring: {undrawn}"


@pytest.mark.slow  # imports every module of the package
def test_at_most_thirty_public_exception_classes_all_defined_in_errors() -> None:
    """The package has at most 30 exception and warning classes, all in speechbandit.errors."""
    classes = public_exception_classes()
    assert len(classes) <= MAX_CLASSES, sorted(cls.__name__ for cls in classes)
    assert {cls.__module__ for cls in classes} == {"speechbandit.errors"}
    assert {cls.__name__ for cls in classes} == set(errors.__all__)


def test_the_drawing_matches_the_classes() -> None:
    """Each drawn class exists; its drawn parent and bracketed built-in base are direct bases."""
    drawn = drawn_tree()
    assert len(drawn) == len(errors.__all__)
    for name, (parent, builtin) in drawn.items():
        cls = getattr(errors, name)
        assert issubclass(cls, BaseException), name
        if parent is not None:
            assert getattr(errors, parent) in cls.__bases__, f"{name} is drawn under {parent}"
        if builtin is not None:
            assert getattr(builtins, builtin) in cls.__bases__, f"{name} is drawn as a {builtin}"


def test_bad_input_is_a_value_error_and_other_causes_are_not() -> None:
    """The ValueError / ImportError / AssertionError bases users catch are kept."""
    assert issubclass(errors.InvalidArgumentError, ValueError)
    assert issubclass(errors.MissingExtraError, ImportError)
    assert issubclass(errors.ConformanceError, AssertionError)
    for cause in (errors.ClosedError, errors.LedgerError, errors.AdapterError):
        assert not issubclass(cause, ValueError)


def renamed_offers() -> list[tuple[str, str]]:
    """(module, old name) for every 0.1 exception name a public module still serves."""
    offers = []
    for module in public_modules():
        for old in errors._RENAMED:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)
                if hasattr(module, old):
                    offers.append((module.__name__, old))
    return offers


@pytest.mark.slow  # imports every module of the package
def test_every_old_name_is_still_served_somewhere() -> None:
    """Each renamed class of 0.1 is importable from at least its old module."""
    assert {old for _, old in renamed_offers()} == set(errors._RENAMED)
    for module, old in [
        ("speechbandit.fleet", "FleetAuthError"),
        ("speechbandit.fleet.link", "FleetUnavailableError"),
        ("speechbandit.ledger", "LedgerClosedError"),
        ("speechbandit.adapters.sota", "SotaLinkError"),
        ("speechbandit.adapters.speech", "SynthesizerClosedError"),
        ("speechbandit.robot", "RobotBusyError"),
        ("speechbandit.analysis", "InteractionTableError"),
        ("speechbandit.sim", "SchedulerError"),
    ]:
        assert (module, old) in renamed_offers()


@pytest.mark.slow  # imports every module of the package
def test_an_old_name_is_its_new_class_with_a_deprecation_warning() -> None:
    """speechbandit.fleet.FleetAuthError is errors.AuthError, and says so with a warning."""
    for module, old in renamed_offers():
        new = errors._RENAMED[old]
        with pytest.warns(DeprecationWarning, match=f"{old}.*speechbandit.errors.{new}"):
            cls = getattr(importlib.import_module(module), old)
        assert cls is getattr(errors, new), (module, old)


def test_except_old_name_keeps_catching() -> None:
    """`except FleetAuthError` catches what the fleet raises now."""
    with pytest.warns(DeprecationWarning):
        from speechbandit.fleet import FleetAuthError  # type: ignore[attr-defined]
    with pytest.raises(FleetAuthError):
        raise errors.AuthError("Redis refused the password", component="fleet")


def test_unknown_attributes_still_raise_attribute_error() -> None:
    """The alias hook does not swallow typos."""
    with pytest.raises(AttributeError, match="FleetAuthErorr"):
        speechbandit.fleet.FleetAuthErorr  # type: ignore[attr-defined]  # noqa: B018
    with pytest.raises(InvalidArgumentError):
        errors._renamed("speechbandit.fleet", "NotARenamedError")


def test_a_closed_learner_says_it_is_the_ledger(tmp_path: Path) -> None:
    """One ClosedError for every component; the component is an attribute."""
    learner = Learner.open(tmp_path / "l.db", ThompsonSampling(SPEECH_ARMS, seed=1))
    learner.close()
    with pytest.raises(ClosedError) as caught:
        learner.decide()
    assert caught.value.component == "ledger"
