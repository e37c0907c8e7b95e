"""docs/architecture.md, checked: three wings, the core imports neither, no import cycles.

The import graph is read from the source (AST), so a function-level import counts as
much as one at the top of a module: the loop ledger -> fleet -> ledger was hidden in one.
"""

from __future__ import annotations

import ast
import functools
from collections.abc import Iterator
from pathlib import Path

import speechbandit

PACKAGE = Path(speechbandit.__file__).parent

#: The first part of a module's name under speechbandit -> its wing (docs/architecture.md).
WINGS = {
    **dict.fromkeys(
        ("arms", "beta", "checks", "closable", "context", "errors", "ledger", "policies"),
        "core",
    ),
    **dict.fromkeys(("_deprecated", "_extras", "propensity", "protocols", "rewards"), "core"),
    **dict.fromkeys(("_predictions", "_toml"), "core"),
    **dict.fromkeys(("robot", "adapters", "console", "fleet", "perception"), "robot"),
    **dict.fromkeys(("paper", "analysis", "sim", "demo", "schedule"), "study"),
    # Outside the wings: the command line and the testing kit may use all three.
    "cli": "tools",
    "testing": "tools",
}

#: Edges still to go, each with whoever removes it. The policy registry (issue 23 item 1) makes
#: the fleet policy register itself, so policies/__init__.py stops importing the fleet.
KNOWN = {("speechbandit.policies", "speechbandit.fleet.policy")}


def module_name(path: Path) -> str:
    parts = ["speechbandit", *path.relative_to(PACKAGE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(path): path for path in PACKAGE.rglob("*.py")}


def wing(module: str) -> str:
    parts = module.split(".")
    return "root" if len(parts) == 1 else WINGS[parts[1]]


def imports(module: str) -> Iterator[tuple[str, bool]]:
    """(imported speechbandit module, at module level?) for every import statement in it."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]

    def walk(node: ast.AST, top: bool) -> Iterator[tuple[str, bool]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                for alias in child.names:
                    sub = f"{target}.{alias.name}"
                    if (sub if sub in MODULES else target) in MODULES:
                        yield (sub if sub in MODULES else target), top
            elif isinstance(child, ast.Import):
                yield from ((a.name, top) for a in child.names if a.name in MODULES)
            is_type_checking = isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(
                child.test
            )
            inner = isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            yield from walk(child, top and not inner and not is_type_checking)

    yield from walk(ast.parse(path.read_text(encoding="utf-8")), True)


@functools.cache
def edges() -> frozenset[tuple[str, str, bool]]:
    return frozenset((a, b, top) for a in MODULES for b, top in imports(a) if a != b)


def test_every_module_belongs_to_a_wing() -> None:
    """A new top-level module must be placed in a wing here and on docs/architecture.md."""
    assert all(wing(module) for module in MODULES)


def test_the_core_imports_neither_wing() -> None:
    """No core module imports the robot or study wing, even inside a function."""
    wrong = sorted(
        (a, b)
        for a, b, _ in edges()
        if wing(a) == "core" and wing(b) in ("robot", "study") and (a, b) not in KNOWN
    )
    assert not wrong, f"the core must not import the wings: {wrong}"


def test_the_robot_wing_does_not_import_the_study() -> None:
    """The robot runs without the simulator or the analysis (the demo is the study's)."""
    wrong = sorted((a, b) for a, b, _ in edges() if wing(a) == "robot" and wing(b) == "study")
    assert not wrong, f"the robot wing must not import the study wing: {wrong}"


def test_no_module_imports_the_package_root() -> None:
    """Only the command line may go through ``import speechbandit``'s lazy table."""
    wrong = sorted(
        a for a, b, _ in edges() if b == "speechbandit" and wing(a) not in ("tools", "root")
    )
    assert not wrong


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for other in sorted(graph.get(node, ())):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_no_import_cycles_at_module_level() -> None:
    """Module-level imports form no cycle."""
    graph: dict[str, set[str]] = {}
    for a, b, top in edges():
        if top:
            graph.setdefault(a, set()).add(b)
    assert cycles(graph) == []


def test_the_ledger_and_the_fleet_form_no_loop_even_inside_functions() -> None:
    """The fleet imports the ledger; the ledger is handed a Sync and imports no fleet."""
    graph: dict[str, set[str]] = {}
    for a, b, _ in edges():
        if (a, b) not in KNOWN:
            graph.setdefault(a, set()).add(b)
    for component in cycles(graph):
        assert not any(m.startswith("speechbandit.fleet") for m in component), component


def test_the_cycle_finder_finds_a_cycle() -> None:
    """The check above can fail."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
