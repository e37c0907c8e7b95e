"""The install works as the README says: a wheel, a fresh venv, the demo, the testing kit.

speechbandit is not on PyPI, so the README opens with an install from a clone; a bare
``pip install`` runs ``speechbandit demo`` or fails with one line naming the extra to add
from the clone. CI runs exactly the README's test command.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def first_screen() -> str:
    return README.split("## What is in the box")[0]


def test_readme_opens_with_an_install_that_works() -> None:
    screen = first_screen()
    assert "not on PyPI" in screen
    assert not re.search(r"^pip install speechbandit\b", screen, re.MULTILINE)
    assert re.search(r"^pip install \.\s", screen, re.MULTILINE)
    assert "python -m build" in screen
    assert "scripts/setup && .venv/bin/speechbandit demo" in screen


def test_ci_runs_exactly_the_readme_test_command() -> None:
    (command,) = re.findall(r"^scripts/setup && \.venv/bin/python -m pytest.*$", README, re.M)
    assert "-n " in command  # both cores (pytest-xdist)
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    assert ci[-1] == command
    assert any(".venv/bin/mkdocs build --strict" in line for line in ci)


def test_setup_installs_what_the_tests_drive() -> None:
    setup = (ROOT / "scripts" / "setup").read_text(encoding="utf-8")
    for package in ("espeak-ng", "sox", "chromium", "redis-server", "fonts-ipafont-gothic"):
        assert package in setup
    assert setup.count('step "') >= 5  # says what it does, a line per step


def test_all_extra_covers_every_run_time_extra() -> None:
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"
    ]
    (everything,) = extras["all"]
    named = set(re.search(r"\[(.*)\]", everything).group(1).split(","))  # type: ignore[union-attr]
    assert named == {
        "serial",
        "google",
        "openai",
        "analysis",
        "plot",
        "console",
        "fleet",
        "sweep",
        "camera",
        "sphinx",
        "ja",
        "audio",
        "fast",
    }
    dev = set(re.search(r"\[(.*)\]", extras["dev"][0]).group(1).split(","))  # type: ignore[union-attr]
    assert set(extras) - {"dev"} <= dev | named


def venv_run(
    venv: Path, *argv: str, cwd: Path, timeout: float = 900
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    return subprocess.run(
        [str(venv / "bin" / argv[0]), *argv[1:]],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


PLUGIN_TEST = """
from speechbandit import SPEECH_ARMS, ThompsonSampling
from speechbandit.testing import check_policy, strategies


def test_the_fixtures_come_from_the_entry_point(ledger_path, learner_factory, sota_emulator):
    learner = learner_factory()
    learner.reward(learner.decide().id, 1.0)
    assert learner.path == ledger_path and sota_emulator.port.startswith("/dev/")


def test_the_kit_runs():
    check_policy(lambda seed: ThompsonSampling(SPEECH_ARMS, seed=seed), laws=["is a policy"])
    assert strategies.arm_sets().example()
"""


@pytest.mark.slow
def test_the_wheel_installs_into_a_fresh_venv_and_runs_the_demo(tmp_path: Path) -> None:
    pytest.importorskip("build")
    built = subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(tmp_path / "dist"), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert built.returncode == 0, built.stdout + built.stderr
    (wheel,) = (tmp_path / "dist").glob("speechbandit-*.whl")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=300)

    installed = venv_run(venv, "python", "-m", "pip", "install", "-q", str(wheel), cwd=tmp_path)
    assert installed.returncode == 0, installed.stderr
    bare = venv_run(venv, "speechbandit", "demo", "--visitors", "60", cwd=tmp_path)
    # Without pyserial (the emulated Sota's link) one line says which extra to add, as the
    # README says.
    assert bare.returncode != 0
    (line,) = bare.stderr.strip().splitlines()
    assert line.endswith("pip install '.[serial]' (in a clone of speechbandit)"), line
    assert line.startswith("speechbandit: error: serial is missing"), line

    extras = f"speechbandit[serial,test] @ {wheel.as_uri()}"
    installed = venv_run(venv, "python", "-m", "pip", "install", "-q", extras, cwd=tmp_path)
    assert installed.returncode == 0, installed.stderr
    demo = venv_run(venv, "speechbandit", "demo", "--visitors", "60", "--out", "demo", cwd=tmp_path)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    assert (tmp_path / "demo" / "ledger.db").exists()

    (tmp_path / "test_downstream.py").write_text(textwrap.dedent(PLUGIN_TEST))
    kit = venv_run(
        venv,
        "python",
        "-m",
        "pytest",
        "-q",
        "-p",
        "no:cacheprovider",
        "test_downstream.py",
        cwd=tmp_path,
    )
    assert kit.returncode == 0, kit.stdout + kit.stderr
    assert "2 passed" in kit.stdout
    where = venv_run(
        venv, "python", "-c", "import speechbandit; print(speechbandit.__file__)", cwd=tmp_path
    )
    assert str(venv) in where.stdout  # the wheel's copy, not the source tree
