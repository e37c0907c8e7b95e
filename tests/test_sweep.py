"""Sweeps: the grid, the statistics, sweep.toml, the CLI, and a real Dask cluster."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest

from speechbandit import InvalidArgumentError
from speechbandit.cli import main
from speechbandit.errors import UnavailableError
from speechbandit.robot.config import ConfigError
from speechbandit.sim import SWEEP_COLUMNS, load_sweep, simulate, sweep, sweep_environment

PNG = b"\x89PNG\r\n\x1a\n"
SMALL = {"rounds": 60, "pulls_per_arm": 2, "replications": 40}


@pytest.fixture(scope="module")
def grid() -> object:
    """Two rewards x two forgetting factors, Thompson and uniform, two seeds, serial."""
    return sweep(
        policy=["thompson", "uniform"],
        reward=["R_u", "R_t"],
        forgetting=[1.0, 0.9],
        seeds=[3, 4],
        shares=[0.3, 0.99],
        scheduler="serial",
        **SMALL,
    )


def test_the_grid_is_every_design_once(grid: object) -> None:
    """policy x reward x forgetting x seeds; a policy without forgetting appears once."""
    designs = grid.designs  # type: ignore[attr-defined]
    assert len(designs) == 2 * 2 * 2 + 2 * 2  # thompson: 2 rewards x 2 forgetting x 2 seeds
    assert {d.forgetting for d in designs if d.policy == "uniform"} == {None}
    assert len(set(designs)) == len(designs)
    records = grid.records()  # type: ignore[attr-defined]
    assert list(records[0]) == list(SWEEP_COLUMNS)
    statistics = {r["statistic"] for r in records}
    assert statistics == {
        "regret_mean",
        "regret_quantile",
        "reward_mean",
        "p_best_most_chosen",
        "p_best_found",
        "p_best_empirical",
        "rounds_to_share",
        "rounds_to_share_low",
        "rounds_to_share_high",
    }
    # Uniform sampling's most-played arm is a coin toss: it is judged by its regret and
    # p_best_empirical only.
    uniform = {r["statistic"] for r in records if r["policy"] == "uniform"}
    assert not uniform & {"p_best_most_chosen", "p_best_found"}
    assert "p_best_empirical" in uniform


def test_the_statistics_are_those_of_the_simulation(grid: object) -> None:
    """Each design's rows restate simulate() with the design's seed."""
    environment = sweep_environment("R_t", "paper", 72)
    result = simulate("thompson", environment, seed=4, forgetting=0.9, **SMALL)
    design = {"policy": "thompson", "reward": "R_t", "forgetting": 0.9, "seed": 4}
    value = grid.value  # type: ignore[attr-defined]
    regret = result.regret.sum(axis=1)
    assert value("regret_mean", **design) == pytest.approx(regret.mean())
    assert value("regret_quantile", 0.5, **design) == pytest.approx(np.median(regret))
    assert value("reward_mean", **design) == pytest.approx(result.mean_cumulative_reward)
    best = int(np.argmax(result.mean_rates))
    counts = result.counts
    top = counts == counts.max(axis=1, keepdims=True)
    expected = float((top[:, best] / top.sum(axis=1)).mean())
    assert value("p_best_most_chosen", **design) == pytest.approx(expected)
    # The curve ends where the whole run ends; it starts at the cold start's ties.
    assert value("p_best_found", 72, **design) == pytest.approx(expected)
    curve = grid.select("p_best_found", **design)  # type: ignore[attr-defined]
    assert [r["x"] for r in curve] == list(range(10, 80, 10)) + [72]
    share = (result.chosen == best).mean(axis=0)
    assert value("rounds_to_share", 0.3, **design) == float(np.flatnonzero(share >= 0.3)[0] + 1)
    assert math.isnan(value("rounds_to_share", 0.99, **design))


def test_the_same_seed_gives_the_same_table_and_another_seed_another(grid: object) -> None:
    """A sweep is a function of its arguments; each seed is its own block of replications."""
    again = sweep(
        policy=["thompson", "uniform"],
        reward=["R_u", "R_t"],
        forgetting=[1.0, 0.9],
        seeds=[3, 4],
        shares=[0.3, 0.99],
        scheduler="serial",
        **SMALL,
    )
    assert again.csv_text() == grid.csv_text()  # type: ignore[attr-defined]
    three = grid.value("regret_mean", reward="R_u", policy="thompson", forgetting=1.0, seed=3)  # type: ignore[attr-defined]
    four = grid.value("regret_mean", reward="R_u", policy="thompson", forgetting=1.0, seed=4)  # type: ignore[attr-defined]
    assert three != four


@pytest.mark.slow
def test_a_two_worker_dask_cluster_gives_the_serial_table() -> None:
    """A real distributed.LocalCluster (two worker processes on 127.0.0.1) = a serial run."""
    distributed = pytest.importorskip("distributed")
    arguments = {"reward": ["R_u", "R_c", "R_t"], "forgetting": [1.0, 0.95], "seeds": [1]}
    serial = sweep(scheduler="serial", **arguments, **SMALL)
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
    ) as cluster:
        assert len(cluster.workers) == 2
        fractions: list[float] = []
        pooled = sweep(
            scheduler=cluster.scheduler_address, progress=fractions.append, **arguments, **SMALL
        )
    assert pooled.csv_text() == serial.csv_text()
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and len(fractions) == 6


@pytest.mark.slow
def test_a_scheduler_that_cannot_be_reached_is_a_scheduler_error() -> None:
    """A closed port: UnavailableError naming the address (nothing simulated)."""
    with pytest.raises(UnavailableError, match=r"tcp://127\.0\.0\.1:9"):
        sweep(replications=5, scheduler="tcp://127.0.0.1:9")


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"policy": ["greedy"]}, "'policy' must be one of"),
        ({"reward": "R_x"}, "'reward' must be one of"),
        ({"environment": ["mall"]}, "'environment' must be one of"),
        ({"forgetting": [1.5]}, "'forgetting'"),
        ({"forgetting": []}, "at least one value"),
        ({"forgetting": [0.9, 0.9]}, "twice"),
        ({"pulls_per_arm": [2 * 10**18]}, "'pulls_per_arm'"),
        ({"rounds": [-1]}, "'rounds'"),
        ({"seeds": [1.5]}, "'seeds'"),
        ({"replications": 0}, "'replications'"),
        ({"quantiles": [1.5]}, "'quantiles'"),
        ({"shares": [0.0]}, "'shares'"),
        ({"curve_every": 0}, "'curve_every'"),
        ({"scheduler": ""}, "'scheduler'"),
        ({"workers": 0}, "'workers'"),
        ({"rounds": 0, "pulls_per_arm": 0}, "at least one decision"),
        ({"rounds": 10**9, "replications": 100}, "at most"),
    ],
)
def test_bad_sweeps_are_refused_before_anything_runs(
    arguments: dict[str, object], message: str
) -> None:
    """Every axis and setting is checked (speechbandit.checks) and named."""
    with pytest.raises(InvalidArgumentError, match=message):
        sweep(**{"scheduler": "serial", **arguments})  # type: ignore[arg-type]


def test_sweep_toml_gives_sweeps_arguments(tmp_path: Path) -> None:
    """[grid] axes (lists or lone values) and [run] settings become sweep()'s arguments."""
    path = tmp_path / "sweep.toml"
    path.write_text(
        '[grid]\npolicy = "thompson"\nreward = ["R_u", "R_c"]\nforgetting = [1.0, 0.99]\n'
        "pulls_per_arm = [2, 5]\nrounds = 450\nseeds = [1, 2]\n"
        "[run]\nreplications = 300\nquantiles = [0.1, 0.9]\nshares = [0.5]\ncurve_every = 30\n"
    )
    assert load_sweep(path) == {
        "policy": ("thompson",),
        "reward": ("R_u", "R_c"),
        "forgetting": (1.0, 0.99),
        "pulls_per_arm": (2, 5),
        "rounds": (450,),
        "seeds": (1, 2),
        "replications": 300,
        "quantiles": (0.1, 0.9),
        "shares": (0.5,),
        "curve_every": 30,
    }


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[grid]\nforgeting = [0.9]\n", r"\[grid\] forgeting: unknown key"),
        ("[grids]\n", r"\[grids\]: unknown table"),
        ("grid = 3\n", r"\[grid\]: must be a table"),
        ("[grid]\nforgetting = [1.5]\n", r"\[grid\] forgetting: 'forgetting' must be"),
        ('[grid]\nreward = ["R_x"]\n', r"\[grid\] reward: 'reward' must be one of"),
        ("[run]\nreplications = 0\n", r"\[run\] replications: 'replications' must be"),
        ("[run]\nreplications = true\n", r"\[run\] replications"),
        ("[grid\n", "not valid TOML"),
        ("[grid]\nrounds = 1000000000\n[run]\nreplications = 100\n", "design .* at most"),
        ("[grid]\nrounds = 0\npulls_per_arm = 0\n", "a design needs at least one decision"),
    ],
)
def test_sweep_toml_errors_name_the_file_table_and_key(
    tmp_path: Path, text: str, message: str
) -> None:
    """A typo or a bad value is a ConfigError naming sweep.toml, the table and the key."""
    path = tmp_path / "sweep.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"sweep\.toml: " + message):
        load_sweep(path)


def test_unreadable_sweep_toml_is_a_config_error(tmp_path: Path) -> None:
    """A missing file, a folder, or bytes that are not UTF-8: ConfigError naming the file."""
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00grid")
    for path, message in (
        (tmp_path / "missing.toml", "cannot read"),
        (tmp_path, "cannot read"),
        (binary, "not UTF-8"),
    ):
        with pytest.raises(ConfigError, match=message) as info:
            load_sweep(path)
        assert str(path) in str(info.value)


def test_the_command_writes_the_table_parquet_and_figures(tmp_path: Path) -> None:
    """`speechbandit sweep sweep.toml` writes sweep.csv, sweep.parquet and one PNG per question."""
    config = tmp_path / "sweep.toml"
    config.write_text(
        '[grid]\nreward = ["R_u", "R_t"]\nrounds = 60\npulls_per_arm = 2\n'
        "[run]\nreplications = 30\n"
    )
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = main(
            ["sweep", str(config), "--out", str(tmp_path / "out"), "--scheduler", "serial"]
        )
    assert status == 0
    assert "P(best most chosen)" in out.getvalue() and "thompson R_t paper" in out.getvalue()
    expected = sweep(
        reward=["R_u", "R_t"], rounds=60, pulls_per_arm=2, replications=30, scheduler="serial"
    )
    assert (tmp_path / "out" / "sweep.csv").read_text() == expected.csv_text()
    parquet = pytest.importorskip("pyarrow.parquet")
    table = parquet.read_table(tmp_path / "out" / "sweep.parquet")
    assert table.column_names == list(SWEEP_COLUMNS)
    np.testing.assert_array_equal(  # NaN (a share never reached) equals NaN here
        table.column("value").to_pylist(), [row[-1] for row in expected.rows]
    )
    pytest.importorskip("matplotlib")
    for name in ("p_best_found", "p_best_most_chosen", "regret", "rounds_to_share"):
        assert (tmp_path / "out" / f"{name}.png").read_bytes()[:8] == PNG


def test_the_command_reports_config_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bad sweep.toml exits 1 with the file, table and key on stderr, and writes nothing."""
    config = tmp_path / "sweep.toml"
    config.write_text("[run]\nreplication = 3\n")
    assert main(["sweep", str(config), "--out", str(tmp_path / "out")]) == 1
    assert "[run] replication: unknown key" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_default_starts_and_stops_a_local_cluster() -> None:
    """scheduler=None starts a local Dask cluster: the serial table, and no client is left."""
    distributed = pytest.importorskip("distributed")
    arguments = {"reward": ["R_u", "R_t"], "seeds": [5], **SMALL}
    assert (
        sweep(workers=1, **arguments).csv_text()
        == sweep(scheduler="serial", **arguments).csv_text()
    )
    with pytest.raises(ValueError):
        distributed.get_client()  # the sweep's client was closed with its cluster


def test_a_uniform_baseline_is_judged_by_its_empirically_best_arm(grid: object) -> None:
    """P(correct choice if one picked the arm with the best observed rate at the end)."""
    environment = sweep_environment("R_u", "paper", 72)
    result = simulate("uniform", environment, seed=3, **SMALL)
    best = int(np.argmax(result.mean_rates))
    rates = np.zeros((result.replications, 6))
    for r in range(result.replications):
        for k in range(6):
            mask = (result.chosen[r] == k) & result.observed[r]
            rates[r, k] = result.rewards[r][mask].mean() if mask.any() else -1.0
    top = rates == rates.max(axis=1, keepdims=True)
    expected = float((top[:, best] / top.sum(axis=1)).mean())
    value = grid.value("p_best_empirical", policy="uniform", reward="R_u", seed=3)  # type: ignore[attr-defined]
    assert value == pytest.approx(expected)
    assert value > 0.3  # far above the 1/6 of a random most-played arm


def test_rounds_to_share_has_its_interval_and_never_reached_is_nan(grid: object) -> None:
    design = {"policy": "thompson", "reward": "R_t", "forgetting": 0.9, "seed": 4}
    value = grid.value  # type: ignore[attr-defined]
    low, mid, high = (value(f"rounds_to_share{s}", 0.3, **design) for s in ("_low", "", "_high"))
    assert low <= mid and (math.isnan(high) or mid <= high)
    assert math.isnan(value("rounds_to_share", 0.99, **design))
    assert math.isnan(value("rounds_to_share_low", 0.99, **design))


def test_a_contextual_sweep_judges_the_best_arm_per_context() -> None:
    """In the paper's contextual world (R_t: ND best for 54 % of visitors, FD for 36 %...), a
    context-free policy can be right for one arm's share of the visitors at most; a contextual
    one learns each context's best arm."""
    result = sweep(
        policy=["thompson", "logistic-thompson"],
        reward="R_t",
        environment="paper-contextual",
        rounds=900,
        replications=60,
        seeds=[0],
        scheduler="serial",
    )
    free = result.value("p_best_most_chosen", policy="thompson")
    contextual = result.value("p_best_most_chosen", policy="logistic-thompson")
    assert free <= 0.55
    assert contextual > free + 0.08
    assert result.value("regret_mean", policy="logistic-thompson") < result.value(
        "regret_mean", policy="thompson"
    )
    with pytest.raises(InvalidArgumentError, match="needs an environment with contexts"):
        sweep(policy="linucb", environment="paper", scheduler="serial", replications=2)
