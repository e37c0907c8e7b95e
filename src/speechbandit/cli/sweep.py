"""``speechbandit sweep sweep.toml``: simulate a grid of study designs on Dask, into one table.

Examples
--------
>>> import contextlib, io, pathlib, tempfile
>>> from speechbandit.cli import main
>>> folder = pathlib.Path(tempfile.mkdtemp())
>>> _ = (folder / "sweep.toml").write_text(
...     '[grid]\\nreward = ["R_u", "R_t"]\\n[run]\\nreplications = 50\\n')
>>> out = io.StringIO()
>>> with contextlib.redirect_stdout(out):
...     status = main(["sweep", str(folder / "sweep.toml"), "--out", str(folder / "out"),
...                    "--scheduler", "serial", "--no-figures"])
>>> status, (folder / "out" / "sweep.csv").exists()
(0, True)
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..errors import MissingExtraError
from ._args import positive_number

__all__ = ["HELP", "register"]

HELP = "simulate a grid of study designs (sweep.toml) on Dask into one tidy table"


def register(subparsers: Any) -> None:
    """Add the ``sweep`` subcommand."""
    parser = subparsers.add_parser(
        "sweep",
        help=HELP,
        description=(
            "Simulate every design of the grid in SWEEP_TOML ([grid]: policy, reward, "
            "environment, forgetting, pulls_per_arm, rounds, seeds; [run]: replications, "
            "quantiles, shares, curve_every) and write DIR/sweep.csv (and sweep.parquet with "
            "pyarrow) and one figure per question (with matplotlib). Runs on a local Dask "
            "cluster unless --scheduler names one."
        ),
    )
    parser.add_argument("config", metavar="SWEEP_TOML", help="the sweep's grid and settings")
    parser.add_argument(
        "--out", default="sweep-results", metavar="DIR", help="output folder (sweep-results)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler (tcp://host:8786), or 'serial' for no Dask "
        "(default: a local cluster)",
    )
    parser.add_argument(
        "--workers",
        type=positive_number,
        default=None,
        help="worker processes of the local cluster (default: the CPU count)",
    )
    parser.add_argument("--no-figures", action="store_true", help="write the tables only")
    parser.add_argument(
        "--format",
        default="png",
        choices=("png", "pdf", "svg"),
        help="the figures' format (png)",
    )
    parser.add_argument(
        "--dpi", type=positive_number, default=150, help="resolution of PNG figures (150)"
    )
    parser.set_defaults(handler=run)


def _summary(result: Any) -> str:
    """One line per design: P(most chosen is best), P(empirically best is best) and mean
    regret, averaged over seeds (uniform sampling has no meaningful most-chosen arm: '-')."""
    lines = [f"{'design':<58}{'P(best most chosen)':>20}{'P(best empirical)':>18}"
             f"{'mean regret':>13}"]  # fmt: skip
    seen = set()
    for design in result.designs:
        key = design.key()
        if key in seen:
            continue
        seen.add(key)
        match = dict(zip(("policy", "reward", "environment", "forgetting"), key, strict=False))
        match.update(pulls_per_arm=design.pulls_per_arm, rounds=design.rounds)
        chosen = (
            f"{result.value('p_best_most_chosen', **match):>20.3f}"
            if result.select("p_best_most_chosen", **match)
            else f"{'-':>20}"
        )
        empirical = result.value("p_best_empirical", **match)
        regret = result.value("regret_mean", **match)
        lines.append(f"{design.label():<58}{chosen}{empirical:>18.3f}{regret:>13.2f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``speechbandit sweep``; returns the exit status."""
    from ..sim import load_sweep, sweep
    from .simulate import ProgressBar

    arguments = load_sweep(args.config)
    bar = ProgressBar(sys.stderr)
    try:
        result = sweep(**arguments, scheduler=args.scheduler, workers=args.workers, progress=bar)
    finally:
        bar.close()
    written = result.save(args.out, figures=False)
    if not args.no_figures:
        try:
            written += result.save_figures(args.out, format=args.format, dpi=args.dpi)
        except MissingExtraError as exc:
            print(f"speechbandit: figures skipped: {exc}", file=sys.stderr)
    print(_summary(result))
    print("\nwrote " + ", ".join(str(path) for path in written))
    return 0
