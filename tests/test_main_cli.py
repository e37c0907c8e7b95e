"""The ``speechbandit`` command as a whole: its help, its errors, pipes, and what it imports."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.cli import build_parser, main
from speechbandit.cli._args import DeprecatedAlias

CLI = [sys.executable, "-m", "speechbandit.cli"]


def _parsers(
    parser: argparse.ArgumentParser, name: str = "speechbandit"
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub_name, sub in action.choices.items():
                yield from _parsers(sub, f"{name} {sub_name}")


def test_every_option_has_help_and_shows_its_default() -> None:
    """Every option of every command says what it does and, if it takes a value, its default."""
    checked = 0
    for name, parser in _parsers(build_parser()):
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if action.help == argparse.SUPPRESS or isinstance(action, argparse._SubParsersAction):
                continue
            assert action.help, f"{name} {action.option_strings or action.dest}: no help text"
            if not action.option_strings or action.nargs == 0 or action.required:
                continue
            formatter = parser._get_formatter()
            shown = " ".join(formatter._expand_help(action).split())
            # A None default is described in words ("default: fresh entropy", "required to ...").
            assert "default" in shown or "required" in shown, f"{name} {action.option_strings}"
            squeeze = str.maketrans("", "", " -")  # argparse wraps lines at hyphens too
            assert shown.translate(squeeze) in text.translate(squeeze)
            checked += 1
    assert checked > 30


def test_simulate_help_names_the_defaults_the_issue_asked_for() -> None:
    """``simulate --help`` gives --policy, --replications and --seed a text and a default."""
    result = subprocess.run(
        [*CLI, "simulate", "--help"], capture_output=True, text=True, timeout=60
    )
    text = " ".join(result.stdout.split())
    assert "the policy simulated: a registered kind that simulate runs (default: thompson)" in text
    assert "independent studies simulated (default: 1000)" in text
    assert "--seed SEED seeds the run, so it can be repeated (default: fresh entropy" in text


@pytest.fixture()
def big_store(tmp_path: Path) -> Path:
    """A store with 2,000 pending decisions: ``ledger show`` prints ~150 KB."""
    path = tmp_path / "big.jsonl"
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=3)) as learner:
        for _ in range(2000):
            learner.decide()
    return path


def test_a_reader_that_closes_early_ends_the_command_quietly(big_store: Path) -> None:
    """``speechbandit ledger show ... | head -1``: status 0 and nothing on stderr."""
    process = subprocess.Popen(
        [*CLI, "ledger", "show", str(big_store), "--pending", "2000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert process.stdout is not None and process.stderr is not None
    first = process.stdout.readline()
    process.stdout.close()  # the reader is gone, as when head exits
    status = process.wait(timeout=60)
    errors = process.stderr.read().decode()
    process.stderr.close()
    assert first.startswith(b"store")
    assert (status, errors) == (0, "")


def test_through_a_shell_pipe_into_head(big_store: Path) -> None:
    """The pipeline the issue gave, in a real shell: head's lines, and no error line."""
    command = " ".join([*CLI, "ledger", "show", str(big_store), "--pending", "2000"])
    result = subprocess.run(
        f"set -o pipefail; {command} | head -3",
        shell=True,
        executable="/bin/bash",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == "" and len(result.stdout.splitlines()) == 3


def test_counts_are_pluralised(tmp_path: Path) -> None:
    """One encounter is "1 encounter", one decision "1 decision"; 0 and 2 take the plural."""
    (tmp_path / "robot.toml").write_text('[store]\npath = "a.jsonl"\n', "utf-8")
    result = subprocess.run(
        [*CLI, "run", "--config", str(tmp_path / "robot.toml"), "--quiet"],
        input="hello\n\n",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert "(created, 0 decisions," in result.stdout
    assert "= served 1 encounter; 1 decision in the store" in result.stdout
    result = subprocess.run(
        [*CLI, "simulate", "--replications", "1", "--rounds", "1", "--pulls-per-arm", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "1 replication x 7 decisions (1 cold-start pull per arm, then 1 round)" in result.stdout


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["report", "{tmp}/missing.csv", "--out", "{tmp}/out"], "argument INPUT: "),
        (["run", "--config", "{tmp}/missing.toml"], "argument --config: "),
        (["ledger", "show", "{tmp}/missing.db"], "argument PATH: "),
        (["console", "--store", "{tmp}/missing.db"], "--store {tmp}/missing.db does not exist"),
        (["console", "devices", "--store", "{tmp}/nofolder/x.db"], "argument --store: "),
        (["simulate", "--forgetting", "2", "--replications", "1"], "argument --forgetting: "),
        (["simulate", "--forgetting", "0.5", "--policy", "ucb1"], "--forgetting"),
        (["simulate", "--replications", "0"], "argument --replications: "),
        (["demo", "--seed", "-1"], "argument --seed: "),
        (["demo", "--pulls-per-arm", "x"], "argument --pulls-per-arm: "),
        (["console", "--port", "70000"], "argument --port: "),
        (["sota-emulator", "--drop", "2"], "argument --drop: "),
        (["sota-emulator", "--link", "{tmp}/no-folder/sota"], "--link {tmp}/no-folder/sota: "),
        (["console", "add-device", "a", "--role", "tablet", "--store", "{tmp}/x/y.db"], "--store"),
    ],
)
def test_every_error_names_its_option(
    argv: list[str], option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A refused command line says which option (or argument) to fix, in one line."""
    args = [arg.replace("{tmp}", str(tmp_path)) for arg in argv]
    try:
        status = main(args)
    except SystemExit as exit:  # argparse's own refusals
        status = int(str(exit.code))
    error = capsys.readouterr().err
    assert status in (1, 2)
    last = error.strip().splitlines()[-1]  # argparse prints its usage above
    assert "error: " in last and option.replace("{tmp}", str(tmp_path)) in last, error
    assert "Traceback" not in error


def test_the_old_cold_start_spelling_still_works_with_a_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``--cold-start`` acts as ``--pulls-per-arm`` for one release, and says so."""
    with pytest.warns(DeprecationWarning, match="--pulls-per-arm"):
        status = main(
            ["simulate", "--cold-start", "1", "--rounds", "1", "--replications", "1", "--json"]
        )
    captured = capsys.readouterr()
    assert status == 0 and json.loads(captured.out)["pulls_per_arm"] == 1
    assert "--cold-start is deprecated" in captured.err
    assert not any(
        isinstance(a, DeprecatedAlias) and a.help != argparse.SUPPRESS
        for _, p in _parsers(build_parser())
        for a in p._actions
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the new spelling does not warn
        argv = ["simulate", "--pulls-per-arm", "1", "--rounds", "1", "--replications", "1"]
        assert main(argv) == 0


def test_help_imports_no_command_s_dependencies() -> None:
    """``speechbandit --help`` imports the command modules only, not what they run.

    (Measured, not asserted: ``--help`` takes about what ``import speechbandit`` takes.)
    """
    probe = (
        "import sys, json\n"
        "import speechbandit\n"
        "before = set(sys.modules)\n"
        "from speechbandit.cli import main\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(json.dumps(sorted(set(sys.modules) - before)))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, timeout=60
    )
    added = json.loads(result.stdout.splitlines()[-1])
    heavy = (
        "speechbandit.analysis",
        "speechbandit.console",
        "speechbandit.sim",
        "speechbandit.robot",
        "speechbandit.adapters",
        "scipy",
        "starlette",
        "uvicorn",
        "pandas",
        "statsmodels",
        "matplotlib",
    )
    assert [m for m in added if m.startswith(heavy)] == []
    assert "speechbandit.cli.simulate" in added  # the parser did list every command


def test_no_command_module_imports_the_package_init() -> None:
    """The command modules import shared helpers from cli/_args.py, never from cli/__init__."""
    folder = Path(__file__).resolve().parent.parent / "src" / "speechbandit" / "cli"
    modules = [m for m in folder.glob("*.py") if m.name not in ("__init__.py", "__main__.py")]
    assert len(modules) >= 9
    for module in modules:
        text = module.read_text("utf-8")
        code = text.split('"""', 2)[-1]  # after the docstring (doctests may call main)
        assert "from . import" not in code and "speechbandit.cli import" not in code, module
