"""The development environment is locked, and the lock keeps the library's promise.

pyproject.toml declares ranges (users install speechbandit beside other packages);
uv.lock pins the whole development environment with hashes, so a clone gives the same
environment on any day. These tests keep the two honest: every locked version of a
direct dependency (run time and every extra) lies inside the range pyproject declares,
the lock covers every extra and pins the tools whose new releases turned CI red, and
scripts/setup installs the lock as it is, never resolving anew.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
LOCK = tomllib.loads((ROOT / "uv.lock").read_text(encoding="utf-8"))


def locked() -> dict[str, Version]:
    return {
        canonicalize_name(p["name"]): Version(p["version"])
        for p in LOCK["package"]
        if "version" in p and p["name"] != "speechbandit"
    }


def direct_requirements() -> list[tuple[str, Requirement]]:
    """Every requirement pyproject declares, and where (speechbandit's own extras left out)."""
    project = PYPROJECT["project"]
    found = [("dependencies", Requirement(r)) for r in project["dependencies"]]
    for extra, reqs in project["optional-dependencies"].items():
        for r in reqs:
            req = Requirement(r)
            if canonicalize_name(req.name) != "speechbandit":
                found.append((f"extra {extra}", req))
    return found


@pytest.mark.parametrize(
    ("where", "requirement"),
    direct_requirements(),
    ids=[f"{w}:{r.name}" for w, r in direct_requirements()],
)
def test_every_locked_direct_dependency_is_inside_its_declared_range(
    where: str, requirement: Requirement
) -> None:
    versions = locked()
    name = canonicalize_name(requirement.name)
    assert name in versions, f"{requirement} ({where}) is not in uv.lock: run scripts/lock"
    assert requirement.specifier.contains(versions[name], prereleases=True), (
        f"uv.lock has {name} {versions[name]}, outside {where}'s range {requirement}"
    )


def test_the_library_declares_ranges_not_pins() -> None:
    for where, requirement in direct_requirements():
        for spec in requirement.specifier:
            assert spec.operator != "==", f"{where} pins {requirement}: declare a range"


def test_the_lock_pins_the_tools_that_broke_ci() -> None:
    versions = locked()
    for name in (
        "mypy",
        "ruff",
        "numpy",
        "scipy",
        "scipy-stubs",
        "pytest",
        "hypothesis",
        "matplotlib",
        "redis",
        "dask",
        "pandas",
    ):
        assert name in versions, name


def test_the_lock_covers_every_extra() -> None:
    (speechbandit,) = [p for p in LOCK["package"] if p["name"] == "speechbandit"]
    assert set(speechbandit["optional-dependencies"]) == set(
        PYPROJECT["project"]["optional-dependencies"]
    )


def test_every_locked_distribution_carries_a_hash() -> None:
    for package in LOCK["package"]:
        if package["name"] == "speechbandit":
            continue
        files = [*package.get("wheels", []), *([package["sdist"]] if "sdist" in package else [])]
        assert files, package["name"]
        assert all(f.get("hash", "").startswith("sha256:") for f in files), package["name"]


def test_setup_installs_the_lock_without_resolving() -> None:
    setup = (ROOT / "scripts" / "setup").read_text(encoding="utf-8")
    (sync,) = [
        line for line in setup.splitlines() if re.search(r"uv sync\b", line) and "step" not in line
    ]
    assert "--frozen" in sync and "--extra dev" in sync
    assert "pip install --quiet -e" not in setup  # the old, resolving install
    version = re.search(r"^UV_VERSION=(\S+)$", setup, re.M)
    assert version is not None
    lock_script = (ROOT / "scripts" / "lock").read_text(encoding="utf-8")
    assert "UV_VERSION" in lock_script and "uv lock --upgrade" in lock_script


def test_ci_prints_a_line_per_phase_and_checks_the_lock() -> None:
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    for name in ("setup", "lock", "lint", "types", "docs"):
        assert re.search(rf"^(\w+=\S+ )*phase {name} ", ci, re.M), name
    assert "uv lock --check" in ci
