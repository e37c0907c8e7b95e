"""The docs site builds strictly: every page in the nav, every link and reference resolves."""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        importlib.util.find_spec("mkdocs") is None, reason="mkdocs is not installed (extra docs)"
    ),
]


def build(config: Path, site: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1", "PYTHONPATH": str(ROOT / "src")}
    argv = [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)]
    return subprocess.run(argv, capture_output=True, text=True, env=env, timeout=300)


RAW_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj|const):`")


def test_the_site_builds_strictly(tmp_path: Path) -> None:
    """The site builds, and no docstring's Sphinx role (:class:`...`) shows raw in it."""
    done = build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "site" / "reference" / "testing" / "index.html").exists()
    raw = {
        page.relative_to(tmp_path / "site").as_posix(): RAW_ROLE.findall(text)[:3]
        for page in (tmp_path / "site").rglob("*.html")
        if RAW_ROLE.search(text := page.read_text(encoding="utf-8"))
    }
    assert raw == {}
    # The roles became links: :func:`read_interactions` in the analysis package's docstring.
    analysis = (tmp_path / "site" / "reference" / "analysis" / "index.html").read_text("utf-8")
    assert (
        'href="#speechbandit.analysis.read_interactions"><code>read_interactions()</code></a>'
        in analysis
    )


def test_every_docs_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = [p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")]
    assert [page for page in pages if page not in nav] == []


def test_a_broken_link_or_reference_fails_the_build(tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs)
    config = tmp_path / "mkdocs.yml"
    text = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    config.write_text(text.replace("paths: [src]", f"paths: [{ROOT / 'src'}]"), encoding="utf-8")
    page = docs / "index.md"
    original = page.read_text(encoding="utf-8")
    page.write_text(original + "\nSee [gone](no-such-page.md).\n", encoding="utf-8")
    assert build(config, tmp_path / "a").returncode != 0
    page.write_text(original + "\n::: speechbandit.no_such_module\n", encoding="utf-8")
    assert build(config, tmp_path / "b").returncode != 0
