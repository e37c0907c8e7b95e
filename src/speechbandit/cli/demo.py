"""``speechbandit demo``: the whole field study offline, in seconds, with the real loop.

See docs/demo.md.
"""

from __future__ import annotations

import argparse
import logging
import sys

from ._args import DeprecatedAlias, whole_number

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
    from ..paper import REWARDS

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
    parser.add_argument(
        "--reward",
        choices=(*REWARDS, "uniform", "all"),
        default="R_u",
        help="the reward learnt from, 'uniform' (the baseline) or 'all' (R_u, R_c, R_t and "
        "uniform through the real loop, one ledger each under --out)",
    )
    parser.add_argument(
        "--visitors", type=_count, default=480, help="visitors (encounters) to serve"
    )
    parser.add_argument("--seed", type=whole_number, default=1, help="seeds everything")
    parser.add_argument(
        "--out", default="speechbandit-demo", metavar="DIR", help="output directory"
    )
    parser.add_argument(
        "--pulls-per-arm", type=whole_number, default=5, help="cold-start pulls of every arm"
    )
    parser.add_argument(
        "--cold-start",
        dest="pulls_per_arm",
        type=whole_number,
        action=DeprecatedAlias,
        new="--pulls-per-arm",
    )
    parser.add_argument(
        "--audio",
        type=_audio,
        default=12,
        metavar="N",
        help="synthesize the first N encounters' speech (-1 all, 0 none)",
    )
    parser.add_argument(
        "--speak", action="store_true", help="play the speech on the speakers (aplay), not WAV"
    )
    parser.add_argument("--no-report", action="store_true", help="skip the analysis report")
    parser.add_argument(
        "--context",
        action="store_true",
        help="learn from each visitor's context (crowd, group, motivation as they approach; "
        "asking the way from their first words) with logistic Thompson sampling",
    )
    parser.add_argument(
        "--camera",
        metavar="VIDEO",
        help="the visitors are the people who come near in this video file (or stream URL), "
        "each with the group and crowd its frames show (extra 'camera'; at most --visitors; "
        "default: simulated arrivals, no camera)",
    )
    parser.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from ..robot.demo import run_demo, run_study, summary, summary_study

    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    options = {
        "visitors": args.visitors,
        "seed": args.seed,
        "pulls_per_arm": args.pulls_per_arm,
        "audio_encounters": args.audio,
        "speak": args.speak,
        "report": not args.no_report,
        "progress": sys.stderr,
        "context": args.context,
    }
    if args.camera is not None:
        options["camera"] = args.camera
    if args.reward == "all":
        print(summary_study(run_study(args.out, **options)))
        return 0
    print(summary(run_demo(args.out, reward=args.reward, **options)))
    return 0
