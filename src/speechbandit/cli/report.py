"""``speechbandit report INPUT --out DIR``: the study analysis in one call."""

from __future__ import annotations

import argparse
from typing import Any

from ._args import plural, positive_number, whole_number

__all__ = ["HELP", "register"]

HELP = "analyse a deployment log: tables, figures, GLMs, off-policy estimates"


def register(subparsers: Any) -> None:
    """Add the ``report`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "report",
        help=HELP,
        description=(
            "Read interaction tables (.csv) or ledger stores (.db, .jsonl), one or several "
            "(one per condition, say: every condition is drawn side by side), and write "
            "descriptive tables, figures, posterior summaries, GLMs, off-policy estimates "
            "and report.md / report.html into DIR."
        ),
    )
    parser.add_argument(
        "input", metavar="INPUT", nargs="+", help="interaction table CSVs or ledger stores"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--formula", default=None, help="GLM formula (default: the paper's)")
    parser.add_argument(
        "--codes",
        default=None,
        metavar="CSV",
        help="coding CSV, one column per coder, for kappa (default: none)",
    )
    parser.add_argument("--seed", type=whole_number, default=0, help="bootstrap seed")
    parser.add_argument(
        "--bootstrap", type=positive_number, default=2000, help="bootstrap replicates"
    )
    parser.add_argument(
        "--format",
        default="png,pdf,svg",
        metavar="LIST",
        help="figure formats, comma-separated, of png, pdf, svg",
    )
    parser.add_argument("--dpi", type=whole_number, default=300, help="resolution of PNG figures")
    parser.add_argument(
        "--signal",
        action="append",
        default=None,
        metavar="NAME",
        help="a reward column beyond those found (repeatable; none by default)",
    )
    parser.add_argument(
        "--schedule",
        default=None,
        metavar="CSV",
        help=(
            "the study's schedule (speechbandit schedule): conditions are compared with "
            "block, slot and weekday as covariates (default: weekday only)"
        ),
    )
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from ..analysis.interaction_table import read_interactions
    from ..analysis.report import write_report

    table = read_interactions(args.input, signals=args.signal)
    report = write_report(
        table,
        args.out,
        formula=args.formula,
        codes=args.codes,
        seed=args.seed,
        n_bootstrap=args.bootstrap,
        format=args.format,
        dpi=args.dpi,
        schedule=args.schedule,
    )
    print(f"wrote {plural(len(report.files), 'file')} to {report.directory}")
    for note in report.notes:
        print(f"note: {note}")
    return 0
