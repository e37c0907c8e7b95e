"""``speechbandit fleet status URL --fleet NAME``: the robots of a fleet and what they learnt."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

__all__ = ["HELP", "register"]

HELP = "show a fleet of robots sharing one policy through Redis"


def register(subparsers: Any) -> None:
    """Add the ``fleet`` subcommand."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "fleet",
        help=HELP,
        description=(
            "Robots that share one policy through Redis (robot.toml [fleet]). Credentials come "
            "from SPEECHBANDIT_FLEET_USERNAME / SPEECHBANDIT_FLEET_PASSWORD (or "
            "SPEECHBANDIT_FLEET_PASSWORD_FILE), never from the command line."
        ),
    )
    actions = parser.add_subparsers(title="actions", metavar="ACTION")
    status = actions.add_parser(
        "status", help="robots, last seen, lag (entries not yet applied), the fleet's posteriors"
    )
    status.add_argument("url", metavar="URL", help="redis://HOST:PORT/DB or rediss://...")
    status.add_argument("--fleet", required=True, metavar="NAME", help="the fleet's name")
    status.add_argument(
        "--json", action="store_true", help="print the status as JSON (default: a table)"
    )
    status.set_defaults(handler=_status)

    def usage(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(handler=usage)


def _status(args: argparse.Namespace) -> int:
    from ..fleet import fleet_status

    status = fleet_status(args.url, args.fleet)
    if args.json:
        print(json.dumps(status, indent=2, sort_keys=True))
        return 0
    entries = status["entries"]
    print(
        f"fleet {status['fleet']} on {status['server']}: "
        f"{entries} {'entry' if entries == 1 else 'entries'} on the stream"
    )
    robots = status["robots"]
    if not robots:
        print("no robot has reported yet")
    else:
        print(f"{'robot':<20} {'last seen':>12} {'lag':>6} {'unpublished':>12} {'refused':>8}")
        for robot in robots:
            lag = f"{robot['lag']}+" if robot["lag"] >= 1000 else str(robot["lag"])
            print(
                f"{robot['robot']:<20} {_ago(robot['seconds_ago']):>12} "
                f"{lag:>6} {robot['unpublished']:>12} {robot.get('skipped', 0):>8}"
            )
    if status["posteriors"]:
        print(f"{'arm':<6} {'alpha':>10} {'beta':>10} {'mean':>7}")
        for arm, (alpha, beta) in status["posteriors"].items():
            print(f"{arm:<6} {alpha:>10.2f} {beta:>10.2f} {alpha / (alpha + beta):>7.3f}")
    if status.get("partial"):
        print("(posteriors folded from the snapshot and the first 5,000 entries after it only)")
    if status["skipped"]:
        print(f"{status['skipped']} stream entries refused (malformed, forged or out of bounds)")
    if status.get("bad_heartbeats"):
        print(f"{status['bad_heartbeats']} heartbeats that do not read (or are unsigned) left out")
    if not status.get("signed"):
        print("entries are not signed: set SPEECHBANDIT_FLEET_KEY on every robot (docs/fleet.md)")
    return 0


def _ago(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "never"
    if seconds < 60:
        return f"{seconds:.0f} s ago"
    if seconds < 3600:
        return f"{seconds / 60:.0f} min ago"
    return f"{seconds / 3600:.1f} h ago"
