"""``speechbandit schedule``: a counterbalanced study schedule (docs/study-design.md)."""

from __future__ import annotations

import argparse
from datetime import date
from typing import Any

from ._args import plural, positive_number, whole_number

__all__ = ["HELP", "register"]

HELP = "draw a counterbalanced study schedule: which condition runs in which block"


def _day(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a date like 2026-03-02, got {text!r}") from None


def register(subparsers: Any) -> None:
    """Add the ``schedule`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "schedule",
        help=HELP,
        description=(
            "Cut DAYS days from START into BLOCKS blocks a day and give every block a "
            "condition, so that each condition gets the same number of blocks (within one) "
            "and the same number of weekend blocks (within one), randomised within those "
            "constraints (a stratified permuted-block design). Writes date, block, slot, "
            "weekday, weekend, start, end, condition rows; 'speechbandit run --schedule' "
            "follows them."
        ),
    )
    parser.add_argument(
        "--conditions",
        required=True,
        metavar="LIST",
        help="comma-separated conditions: learnt signals and 'uniform' (R_u,R_c,R_t,uniform)",
    )
    parser.add_argument("--start", required=True, type=_day, help="the first day, YYYY-MM-DD")
    parser.add_argument("--days", required=True, type=positive_number, help="days of the study")
    parser.add_argument("--blocks", type=positive_number, default=1, help="blocks per day")
    parser.add_argument("--seed", required=True, type=whole_number, help="randomisation seed")
    parser.add_argument(
        "--hours", default="10:00-18:00", help="opening hours cut into blocks (10:00-18:00)"
    )
    parser.add_argument("--out", required=True, metavar="CSV", help="the schedule to write")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from ..schedule import DESIGN, make_schedule

    conditions = [c.strip() for c in args.conditions.split(",") if c.strip()]
    plan = make_schedule(
        conditions,
        start=args.start,
        days=args.days,
        blocks=args.blocks,
        seed=args.seed,
        hours=args.hours,
    )
    path = plan.write_csv(args.out)
    total, weekend = plan.counts(), plan.counts(weekend=True)
    print(f"{path}: {plural(len(plan.blocks), 'block')}, {DESIGN}, seed {args.seed}")
    for condition in conditions:
        print(
            f"  {condition}: {plural(total.get(condition, 0), 'block')}, "
            f"{weekend.get(condition, 0)} on weekends"
        )
    return 0
