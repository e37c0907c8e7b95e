"""Inputs whose cost has no bound are refused with a speechbandit error, by name (issue 24, item 7).

A robot.toml or sweep.toml nested thousands deep raised a raw RecursionError from
tomllib; ``simulate --pulls-per-arm 1000000000`` tried to allocate 45 GiB. Each is a
clear error now, raised before any work or any file is made.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from speechbandit.errors import InvalidArgumentError
from speechbandit.robot.config import ConfigError, load_config
from speechbandit.sim import MAX_CHUNK_BYTES, paper_environment, simulate
from speechbandit.sim.sweeps import load_sweep

PAPER_ENVIRONMENT = paper_environment("R_u", "uniform")

DEEP = {
    "arrays": "x = " + "[" * 5000 + "]" * 5000 + "\n",
    "inline tables": "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
    "just past the limit": "x = " + "[" * 40 + "]" * 40 + "\n",
}


@pytest.mark.parametrize("text", DEEP.values(), ids=DEEP.keys())
def test_deeply_nested_robot_toml_is_a_config_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "robot.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"robot.toml: nested more than 32 levels deep"):
        load_config(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.toml"]


@pytest.mark.parametrize("text", DEEP.values(), ids=DEEP.keys())
def test_deeply_nested_sweep_toml_is_a_config_error(tmp_path: Path, text: str) -> None:
    path = tmp_path / "sweep.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError, match=r"sweep.toml: nested more than 32 levels deep"):
        load_sweep(path)


def test_a_simulation_too_large_for_memory_is_refused_before_allocating() -> None:
    with pytest.raises(InvalidArgumentError, match=r"GiB at once; at most 2 GiB"):
        simulate(
            "thompson", PAPER_ENVIRONMENT, rounds=450, pulls_per_arm=10**9, replications=1, seed=0
        )
    # The bound is on one chunk: the same work in smaller chunks is accepted up to it.
    per_replication = 6 * 5 + 10**6
    assert 1000 * per_replication * 64 > MAX_CHUNK_BYTES
    with pytest.raises(InvalidArgumentError, match="smaller chunk_size"):
        simulate("uniform", PAPER_ENVIRONMENT, rounds=10**6, replications=1000, seed=0)


def test_the_cli_refuses_the_45_gib_simulation_in_one_line() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "speechbandit.cli",
            "simulate",
            "--pulls-per-arm",
            "1000000000",
            "--replications",
            "1",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode != 0
    assert "Traceback" not in done.stderr
    assert "GiB at once" in done.stderr


def test_a_sweep_beyond_its_documented_total_is_refused_before_any_work() -> None:
    from speechbandit.sim.sweeps import MAX_DESIGNS, MAX_SWEEP_DECISIONS, sweep

    with pytest.raises(InvalidArgumentError, match=r"designs \(the product.*at most 10,000"):
        sweep(seeds=range(MAX_DESIGNS + 1), scheduler="serial")
    # 100 designs of 10^9 decisions each: within the per-design cap, past the total.
    assert 100 * 10**9 * 1.01 > MAX_SWEEP_DECISIONS
    with pytest.raises(InvalidArgumentError, match=r"decisions in all"):
        sweep(seeds=range(100), rounds=10**6, replications=1010, scheduler="serial")
