"""``speechbandit sota-emulator``: a Sota bridge on a pty, to try the driver without a robot."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from ..errors import InvalidArgumentError
from ._signals import sigterm_as_interrupt

__all__ = ["HELP", "register"]

HELP = "emulate a Sota robot's serial bridge on a pseudo-terminal"


def register(subparsers: Any) -> None:
    """Add the ``sota-emulator`` subcommand."""
    parser = subparsers.add_parser(
        "sota-emulator",
        help=HELP,
        description=(
            "Start the Sota bridge emulator on a new pseudo-terminal, print its device path"
            " (and socket:// URL with --tcp), and serve until Ctrl-C or SIGTERM."
        ),
    )
    parser.add_argument("--link", help="also make this symlink to the pty (survives reconnects)")
    parser.add_argument("--tcp", action="store_true", help="also serve socket://127.0.0.1:PORT")
    parser.add_argument("--tcp-port", type=int, default=0, help="TCP port (default: any free)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the fault injection")
    parser.add_argument("--drop", type=float, default=0.0, help="probability a reply is lost")
    parser.add_argument(
        "--duplicate", type=float, default=0.0, help="probability a reply is sent twice"
    )
    parser.add_argument(
        "--noise", type=float, default=0.0, help="probability of garbage before a reply"
    )
    parser.add_argument("--verbose", "-v", action="store_true", help="print every command")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Serve until SIGINT or SIGTERM; exit status 0."""
    from ..adapters.sota import SotaEmulator

    def log(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    if args.tcp_port and not args.tcp:
        print("speechbandit: error: --tcp-port needs --tcp", file=sys.stderr)
        return 2
    try:
        emulator = SotaEmulator.on_pty(
            link=args.link,
            tcp=args.tcp,
            tcp_port=args.tcp_port,
            seed=args.seed,
            drop_replies=args.drop,
            duplicate_replies=args.duplicate,
            noise=args.noise,
            log=log if args.verbose else None,
        )
    except OSError as exc:
        raise InvalidArgumentError(f"cannot start the emulator: {exc}") from exc
    with sigterm_as_interrupt(), emulator:
        try:
            print(emulator.port, flush=True)
            if emulator.url is not None:
                print(emulator.url, flush=True)
            print(
                f"Sota emulator on {emulator.port}; try: SotaDriver.open({emulator.port!r})."
                " Ctrl-C stops it.",
                file=sys.stderr,
                flush=True,
            )
            signal.pause()  # until Ctrl-C or SIGTERM
        except KeyboardInterrupt:
            pass
    return 0
