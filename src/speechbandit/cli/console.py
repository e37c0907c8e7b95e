"""``speechbandit console``: serve the reward console; add, list and remove its devices."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path
from typing import Any

from ..errors import InvalidArgumentError
from ._signals import sigterm_as_interrupt

__all__ = ["HELP", "register"]

HELP = "serve the rating tablet, observers' votes and operator status pages"


def register(subparsers: Any) -> None:
    """Add ``console`` (serve) with ``add-device``, ``devices`` and ``remove-device``."""
    parser = subparsers.add_parser(
        "console",
        help=HELP,
        description=(
            "Serve the reward console for a store (opened as its writer). Devices log in with"
            " the URL that 'speechbandit console add-device' prints once."
        ),
    )
    parser.add_argument("--store", help="the decision store (*.db or *.jsonl); must exist")
    parser.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    parser.add_argument(
        "--observer-signal", default="R_c", help="signal of the observers' majority (R_c)"
    )
    parser.add_argument("--voters", type=int, default=3, help="observers per vote (3)")
    parser.set_defaults(handler=_serve)
    commands = parser.add_subparsers(title="console commands", metavar="COMMAND")

    add = commands.add_parser("add-device", help="add a device; prints its login URL once")
    add.add_argument("name", help="the device's name (letters, digits, _ and -)")
    add.add_argument("--role", required=True, choices=("tablet", "observer", "operator"))
    add.add_argument("--store", default=argparse.SUPPRESS, required=True, help="the store")
    add.add_argument("--replace", action="store_true", help="give an existing device a new token")
    add.add_argument(
        "--url", default=None, help="the console's address for the link (http://HOST:PORT)"
    )
    add.set_defaults(handler=_add_device)

    listing = commands.add_parser("devices", help="list the devices")
    listing.add_argument("--store", default=argparse.SUPPRESS, required=True, help="the store")
    listing.set_defaults(handler=_devices)

    remove = commands.add_parser("remove-device", help="remove a device (ends its sessions)")
    remove.add_argument("name")
    remove.add_argument("--store", default=argparse.SUPPRESS, required=True, help="the store")
    remove.set_defaults(handler=_remove_device)


def _registry(args: argparse.Namespace, *, create: bool = True) -> Any:
    from ..console import DeviceRegistry, registry_path

    if not args.store:
        raise InvalidArgumentError("--store is required")
    return DeviceRegistry(registry_path(args.store), create=create)


def _add_device(args: argparse.Namespace) -> int:
    if not Path(args.store).exists():
        # A typo here would print a link that can never log in.
        raise InvalidArgumentError(f"{args.store} does not exist: the robot creates it")
    registry = _registry(args)
    token = registry.add(args.name, args.role, replace=args.replace)
    base = (args.url or "http://127.0.0.1:8000").rstrip("/")
    print(f"{base}/login#token={token}")
    print(
        f"{args.role} {args.name!r} added to {registry.path}; this link is shown only once",
        file=sys.stderr,
    )
    return 0


def _devices(args: argparse.Namespace) -> int:
    for device in _registry(args, create=False).devices():
        print(f"{device.name}\t{device.role}\t{device.created}")
    return 0


def _remove_device(args: argparse.Namespace) -> int:
    _registry(args, create=False).remove(args.name)
    print(f"removed {args.name!r}", file=sys.stderr)
    return 0


def _serve(args: argparse.Namespace) -> int:
    from ..console import AuditLog, Console, audit_path, create_app, serve
    from ..ledger import Learner
    from ..rewards import MajorityVote

    if not args.store:
        raise InvalidArgumentError("--store is required (the store the robot writes)")
    if not Path(args.store).exists():
        raise InvalidArgumentError(f"{args.store} does not exist: the robot creates it")
    votes = MajorityVote(args.voters, signal=args.observer_signal)
    registry = _registry(args)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    learner = Learner.open(args.store)  # safe to share with the server's threads
    try:
        console = Console(learner, votes=votes)
        app = create_app(console, registry, audit=AuditLog(audit_path(args.store)))
        if not registry.devices():
            print(
                "no devices yet: add one with 'speechbandit console add-device NAME --role"
                f" tablet --store {args.store}'",
                file=sys.stderr,
            )
        print(f"console on http://{args.host}:{args.port}/", file=sys.stderr, flush=True)
        # uvicorn shuts down gracefully, then raises the signal again: make SIGTERM, like
        # Ctrl-C, a KeyboardInterrupt, so the store is closed and the exit status is 0.
        with sigterm_as_interrupt():
            try:
                serve(app, args.host, args.port)
            except KeyboardInterrupt:
                pass
    finally:
        learner.close()
    return 0
