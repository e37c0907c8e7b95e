"""speechbandit.__all__ is exactly the documented public API (httpx's test, for a lazy package).

The package imports its public names on first use (PEP 562) from a plain table, and lists
them again for type checkers; the three lists must agree, and each name must be what its
module documents.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import speechbandit

INIT = Path(speechbandit.__file__)


def type_checking_names() -> set[str]:
    """The names the ``if TYPE_CHECKING:`` block of speechbandit/__init__.py imports."""
    tree = ast.parse(INIT.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            for item in node.body:
                assert isinstance(item, ast.ImportFrom)
                names |= {alias.asname or alias.name for alias in item.names}
    return names


def test_all_is_sorted_and_unique() -> None:
    assert speechbandit.__all__ == sorted(set(speechbandit.__all__), key=str.casefold)


def test_all_the_table_and_the_typed_imports_agree() -> None:
    public = set(speechbandit.__all__) - {"__version__"}
    assert set(speechbandit._EXPORTS) == public, "add the name to _EXPORTS and __all__"
    assert type_checking_names() == public, "add the name to the TYPE_CHECKING imports"
    assert list(speechbandit._EXPORTS) == sorted(speechbandit._EXPORTS, key=str.casefold)


def test_every_name_is_its_modules_documented_object() -> None:
    for name, module in speechbandit._EXPORTS.items():
        owner = importlib.import_module(f"speechbandit.{module}")
        assert name in getattr(owner, "__all__", ()), (
            f"speechbandit.{module} does not export {name}"
        )
        value = getattr(speechbandit, name)
        assert value is getattr(owner, name)
        if inspect.isclass(value) or inspect.isfunction(value):
            assert inspect.getdoc(value), f"{name} has no docstring"


def test_star_import_gives_exactly_all() -> None:
    namespace: dict[str, object] = {}
    exec("from speechbandit import *", namespace)
    assert set(namespace) - {"__builtins__"} == set(speechbandit.__all__)


def test_an_unknown_name_is_an_attribute_error() -> None:
    try:
        speechbandit.NoSuchThing  # type: ignore[attr-defined]  # noqa: B018
    except AttributeError as exc:
        assert "NoSuchThing" in str(exc)
    else:
        raise AssertionError("speechbandit.NoSuchThing resolved")


def test_import_speechbandit_is_lazy() -> None:
    """A bare import loads none of the heavy modules (scipy, the robot, the ledger)."""
    code = (
        "import sys, speechbandit; "
        "print(sorted(m for m in ('scipy', 'numpy', 'speechbandit.robot', 'speechbandit.ledger')"
        " if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"
