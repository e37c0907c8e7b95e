"""``speechbandit demo``: the whole field study offline, in seconds, with the real loop.

See docs/demo.md.
"""

from __future__ import annotations

import argparse
import logging
import sys

from ..paper import REWARDS

__all__ = ["HELP", "register"]

HELP = "run the field study offline: simulated visitors, emulated robot, report"


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text}")
    return value


def _audio(text: str) -> int:
    value = int(text)
    if value < -1:
        raise argparse.ArgumentTypeError(f"must be -1 (all), 0 (none) or more, got {text}")
    return value


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``demo`` subcommand."""
    parser = subparsers.add_parser(
        "demo",
        help=HELP,
        description=(
            "Simulated visitors (the paper's context mix and per-arm rates) meet the real "
            "interaction loop: Thompson sampling after a 5 x 6 cold start, the template "
            "responder, espeak-ng to WAV files, the Sota emulator on a pseudo-terminal. "
            "Writes the ledger, the speech and the analysis report under --out."
        ),
    )
    parser.add_argument("--reward", choices=REWARDS, default="R_u", help="the reward learnt from")
    parser.add_argument("--visitors", type=_count, default=480, help="encounters (default 480)")
    parser.add_argument("--seed", type=int, default=1, help="seeds everything (default 1)")
    parser.add_argument(
        "--out", default="speechbandit-demo", help="output directory (./speechbandit-demo/)"
    )
    parser.add_argument(
        "--cold-start", type=int, default=5, help="cold-start pulls per arm (default 5)"
    )
    parser.add_argument(
        "--audio",
        type=_audio,
        default=12,
        metavar="N",
        help="synthesize the first N encounters' speech (default 12, -1 all, 0 none)",
    )
    parser.add_argument(
        "--speak", action="store_true", help="play the speech on the speakers (aplay), not WAV"
    )
    parser.add_argument("--no-report", action="store_true", help="skip the analysis report")
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from ..robot.demo import run_demo, summary

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    if args.seed < 0:
        print("speechbandit: error: --seed must be >= 0", file=sys.stderr)
        return 2
    if args.cold_start < 0:
        print("speechbandit: error: --cold-start must be >= 0", file=sys.stderr)
        return 2
    result = run_demo(
        args.out,
        reward=args.reward,
        visitors=args.visitors,
        seed=args.seed,
        pulls_per_arm=args.cold_start,
        audio_encounters=args.audio,
        speak=args.speak,
        report=not args.no_report,
        progress=sys.stderr,
    )
    print(summary(result))
    return 0
