"""`import speechbandit.analysis` loads no pandas, statsmodels or matplotlib until needed."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("pandas", "statsmodels", "matplotlib")


def _loaded(code: str) -> list[str]:
    program = (
        "import json, sys\n" + code + "\n"
        f"print(json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)))"
    )
    done = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, check=True, timeout=120
    )
    return list(json.loads(done.stdout.strip().splitlines()[-1]))


def test_importing_the_analysis_loads_none_of_them() -> None:
    """The package, its names and every module import without the heavy extras."""
    code = (
        "import speechbandit.analysis as a\n"
        "names = [getattr(a, n) for n in a.__all__]\n"
        "import speechbandit.analysis.report, speechbandit.analysis.figures\n"
        "import speechbandit.analysis.glm, speechbandit.analysis.contextual_ope\n"
        "rows = [{'arm': 'SC', 'phase': 'bandit', 'condition': 'R_u', 'R_u': 1}]\n"
        "a.table2_from_log(a.InteractionTable.from_rows(rows))\n"
        "a.firth_logit([[1.0], [1.0]], [0.0, 1.0])\n"
    )
    assert _loaded(code) == []


def test_a_function_that_needs_one_loads_it() -> None:
    """The GLM loads statsmodels and pandas when it fits; a figure loads matplotlib."""
    pytest.importorskip("statsmodels")
    pytest.importorskip("matplotlib")
    code = (
        "import tempfile, pathlib\n"
        "from speechbandit.analysis import InteractionTable, fit_logit\n"
        "from speechbandit.analysis.figures import plot_arm_share\n"
        "fit_logit({'outcome': [0, 1, 1, 0], 'arm': ['SC', 'SC', 'ND', 'ND']}, 'outcome ~ arm')\n"
        "rows = [{'arm': 'SC', 'phase': 'bandit', 'condition': 'R_u', 'R_u': 1}]\n"
        "plot_arm_share(InteractionTable.from_rows(rows),\n"
        "               pathlib.Path(tempfile.mkdtemp()) / 'f', format='svg')\n"
    )
    assert _loaded(code) == sorted(HEAVY)


def test_every_public_name_resolves_to_its_module() -> None:
    """Each name of speechbandit.analysis.__all__ comes from the module the lazy map names."""
    import speechbandit.analysis as analysis

    for name in analysis.__all__:
        value = getattr(analysis, name)
        module = getattr(value, "__module__", None)
        if name in analysis._SOURCES and isinstance(module, str) and callable(value):
            assert module == f"speechbandit.analysis.{analysis._SOURCES[name]}", name
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        analysis.nope  # noqa: B018
