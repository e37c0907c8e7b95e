"""``speechbandit run --config robot.toml``: the robot's loop with the adapters of a config file.

Visitors' words come from standard input, one line per user turn (see
docs/robot.md); the robot's side of the talk and each encounter's rewards
are printed on standard output. Ctrl-C (or SIGTERM) closes the open
encounter, stores its rewards and closes the store; running again resumes it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from ..errors import InvalidArgumentError
from ._signals import sigterm_as_interrupt

__all__ = ["HELP", "register"]

HELP = "run the robot: visitors' lines on stdin, the learner and adapters from a config"


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help=HELP,
        description=(
            "Serve visitors with the learner, robot, speech and responder of a robot.toml "
            "(docs/robot.md). Input: one line per visitor turn on stdin; a blank line ends "
            "the encounter; '/visitor key=value ...' announces a visitor; '/rate N' rates "
            "the last encounter; '/quit' or end of input stops."
        ),
    )
    parser.add_argument("--config", required=True, help="the robot.toml to run")
    parser.add_argument(
        "--quiet", action="store_true", help="print only the encounters' ids and rewards"
    )
    parser.add_argument(
        "--log-level", default="WARNING", choices=("DEBUG", "INFO", "WARNING", "ERROR")
    )
    parser.add_argument(
        "--console",
        metavar="HOST:PORT",
        type=_address,
        help=(
            "also serve the reward console (tablet, observers, status; extra 'console') for "
            "the same store, e.g. 127.0.0.1:8000; add devices with 'speechbandit console "
            "add-device'"
        ),
    )
    parser.add_argument(
        "--observer-signal", default="R_c", help="the signal the console's observers vote on"
    )
    parser.set_defaults(handler=_run)


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (127.0.0.1:8000), got {text!r}")
    return host.strip("[]"), int(port)


def _start_console(address: tuple[str, int], deployment: Any, store: Any, signal_name: str) -> Any:
    """Serve the reward console in a thread, on the robot's learner and lock."""
    from ..console import (
        AuditLog,
        Console,
        DeviceRegistry,
        audit_path,
        create_app,
        registry_path,
        serve_in_thread,
    )
    from ..rewards import MajorityVote

    robot = deployment.robot
    if robot.observers:
        # Two ballots for one encounter could disagree: let one place count the votes.
        raise InvalidArgumentError(
            "--console collects the observers' votes on its own page, and the config's "
            "[[rewards.observers]] collects them on stdin: remove [[rewards.observers]] "
            "(the console's --observer-signal says what they vote on), or run without --console"
        )

    def just_ended() -> str | None:
        last = robot.status().last
        return None if last is None else str(last.decision_id)

    console = Console(
        deployment.learner,
        lock=robot.lock,
        feed=just_ended,
        votes=MajorityVote(3, signal=signal_name),
    )
    registry = DeviceRegistry(registry_path(store), create=True)
    app = create_app(console, registry, audit=AuditLog(audit_path(store)))
    return serve_in_thread(app, *address)


def _run(args: argparse.Namespace) -> int:
    from ..robot.config import load_config

    logging.basicConfig(
        level=getattr(logging, args.log_level), format="%(levelname)s %(name)s: %(message)s"
    )
    config = load_config(args.config)
    deployment = config.open()
    with sigterm_as_interrupt():
        return _serve(args, config, deployment)


def _serve(args: argparse.Namespace, config: Any, deployment: Any) -> int:
    from ..robot.listener import LineListener

    def show(line: str) -> None:
        if args.quiet and not line.startswith(("=", "!")):  # refusals always show
            return
        print(line, flush=True)

    status = 0
    console = None
    try:
        learner = deployment.learner
        if args.console is not None:
            console = _start_console(args.console, deployment, config.store, args.observer_signal)
            print(f"= console on {console.url}", flush=True)
        show(
            f"= store {config.store} ({'resumed' if deployment.resumed else 'created'}, "
            f"{len(learner)} decisions, learning from {learner.learn_from})"
        )
        listener = LineListener(sys.stdin.buffer)
        try:
            served = deployment.robot.serve(
                listener, silence_timeout=config.silence_timeout, on_event=show
            )
        finally:
            listener.close()
        show(f"= served {served} encounters; {len(learner)} decisions in the store")
    except KeyboardInterrupt:
        show("= stopped; the store is closed and will resume")
        status = 130
    finally:
        if console is not None:
            console.stop()
        deployment.close()
    return status
