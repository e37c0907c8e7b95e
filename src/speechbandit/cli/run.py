"""``speechbandit run --config robot.toml``: the robot's loop with the adapters of a config file.

Visitors' words come from standard input, one line per user turn (see
docs/robot.md), or, with ``[camera]`` and ``[microphone]`` tables, from a camera
and a microphone (docs/perception.md); the robot's side of the talk and each encounter's rewards
are printed on standard output. Ctrl-C (or SIGTERM) closes the open
encounter, stores its rewards and closes the store; running again resumes it.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from ..errors import InvalidArgumentError
from ._args import plural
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
        "--log-level",
        default="WARNING",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        help="the lowest level of log lines printed on stderr",
    )
    parser.add_argument(
        "--console",
        metavar="HOST:PORT",
        type=_address,
        help=(
            "also serve the reward console (tablet, observers, status; extra 'console') for "
            "the same store, e.g. 127.0.0.1:8000; add devices with 'speechbandit console "
            "add-device' (default: no console)"
        ),
    )
    parser.add_argument(
        "--console-trusted-proxy",
        action="append",
        default=None,
        metavar="ADDRESS",
        help=(
            "with --console: a reverse proxy whose X-Forwarded-For/-Proto are believed; "
            "repeat for several (default: none)"
        ),
    )
    parser.add_argument(
        "--observer-signal", default="R_c", help="the signal the console's observers vote on"
    )
    parser.add_argument(
        "--schedule",
        metavar="CSV",
        default=None,
        help=(
            "follow a study schedule ('speechbandit schedule'): each block runs its condition "
            "on its own ledger (the store's name with the condition: mall-R_u.db), learning "
            "from its signal or playing uniformly; the run switches at block boundaries and "
            "stops when no block runs (default: no schedule)"
        ),
    )
    parser.add_argument(
        "--block",
        type=int,
        default=None,
        metavar="N",
        help="with --schedule: run block N now, whatever the time (default: the block of now)",
    )
    parser.set_defaults(handler=_run)


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (127.0.0.1:8000), got {text!r}")
    return host.strip("[]"), int(port)


def _start_console(
    address: tuple[str, int],
    deployment: Any,
    store: Any,
    votes: Any,
    trusted_proxies: list[str] | None = None,
    operator: Any = None,
) -> Any:
    """Serve the reward console in a thread, on the robot's learner."""
    from ..console import (
        AuditLog,
        Console,
        DeviceRegistry,
        audit_path,
        create_app,
        registry_path,
        serve_in_thread,
    )

    robot = deployment.robot

    def just_ended() -> str | None:
        last = robot.status().last
        return None if last is None else str(last.decision_id)

    console = Console(
        deployment.learner,
        feed=just_ended,
        votes=votes,
    )
    registry = DeviceRegistry(registry_path(store), create=True)
    cfg = deployment.config
    app = create_app(
        console,
        registry,
        audit=AuditLog(audit_path(store)),
        context=operator,
        fleet=None if cfg.fleet_url is None else (cfg.fleet_url, cfg.fleet_name),
    )
    return serve_in_thread(app, *address, trusted_proxies=trusted_proxies)


def _console_votes(config: Any, signal_name: str) -> tuple[Any, Any]:
    """The console counts the observers' votes: the config's observed signal, or --observer-signal.

    Two ballots for one encounter could disagree, so with --console the
    robot's own stdin ballots are dropped and the console's page counts them.
    """
    import attrs

    from ..rewards import MajorityVote

    if len(config.observers) > 1:
        raise InvalidArgumentError(
            "--console collects one observed signal on its page, and the config has "
            f"observers for {', '.join(v.signal for v in config.observers)}: keep one in "
            '[rewards] (closure/turns = "observers", [[rewards.observers]]), or run without '
            "--console"
        )
    if config.observers:
        return attrs.evolve(config, observers=()), config.observers[0]
    return config, MajorityVote(3, signal=signal_name)


def _run(args: argparse.Namespace) -> int:
    from ..robot.config import load_config

    logging.basicConfig(
        level=getattr(logging, args.log_level), format="%(levelname)s %(name)s: %(message)s"
    )
    config = load_config(args.config)
    votes = None
    operator = None
    if args.console is not None:
        config, votes = _console_votes(config, args.observer_signal)
        if config.context_operator:
            from ..console import OperatorContext

            # The operator page sets these for the next visitor; the robot asks them.
            operator = OperatorContext(config.operator_variables())
    if args.schedule is not None:
        return _scheduled(args, config, votes, operator)
    if args.block is not None:
        raise InvalidArgumentError("--block needs --schedule")
    # The console's observers' votes reach the learner through the console, not the robot.
    external = () if votes is None else (votes.signal,)
    deployment = config.open(operator=operator, external_signals=external)
    with sigterm_as_interrupt():
        return _serve(args, config, deployment, votes, operator)


def _scheduled(args: argparse.Namespace, config: Any, votes: Any, operator: Any) -> int:
    """Serve block after block of a schedule, each condition on its own ledger."""
    from datetime import datetime

    from ..robot.listener import LineListener
    from ..schedule import BlockListener, condition_config, read_schedule

    schedule = read_schedule(args.schedule)
    for condition in schedule.conditions:
        condition_config(config, condition)  # every condition checked before any store opens
    lines = LineListener(sys.stdin.buffer)
    status = 0
    try:
        while True:
            if args.block is not None:
                block, end = schedule.block(args.block), None
            else:
                now = datetime.now()
                current = schedule.block_at(now)
                if current is None:
                    upcoming = schedule.next_block(now)
                    print(
                        "= no block of the schedule runs now"
                        + (
                            ""
                            if upcoming is None
                            else f"; the next is block {upcoming.block} ({upcoming.condition}) "
                            f"on {upcoming.date.isoformat()} at {upcoming.start:%H:%M}"
                        ),
                        flush=True,
                    )
                    return status
                block, end = current, current.ends
            chosen = condition_config(config, block.condition)
            print(
                f"= block {block.block} ({block.date.isoformat()} {block.start:%H:%M}-"
                f"{block.end:%H:%M}): condition {block.condition}",
                flush=True,
            )
            listener = lines if end is None else BlockListener(lines, end)
            external = () if votes is None else (votes.signal,)
            deployment = chosen.open(operator=operator, external_signals=external)
            with sigterm_as_interrupt():
                status = _serve(args, chosen, deployment, votes, operator, listener)
            if end is None or status != 0 or getattr(listener, "exhausted", True):
                return status
    finally:
        lines.close()


def _serve(
    args: argparse.Namespace,
    config: Any,
    deployment: Any,
    votes: Any = None,
    operator: Any = None,
    listener: Any = None,
) -> int:
    from ..robot.listener import LineListener

    def show(line: str) -> None:
        if args.quiet and not line.startswith(("=", "!")):  # refusals always show
            return
        print(line, flush=True)

    from ..robot.echo import RewardEcho

    status = 0
    console = None
    echo = RewardEcho(deployment.robot, show)  # every reward received, from any source
    try:
        learner = deployment.learner
        if args.console is not None:
            console = _start_console(
                args.console,
                deployment,
                config.store,
                votes,
                args.console_trusted_proxy,
                operator,
            )
            print(f"= console on {console.url}", flush=True)
            echo.start()
        show(
            f"= store {config.store} ({'resumed' if deployment.resumed else 'created'}, "
            f"{plural(len(learner), 'decision')}, learning from {learner.learn_from})"
        )
        owned = listener is None
        if listener is None:
            # [camera] and [microphone] make the loop hands-free; without them, lines on stdin.
            listener = deployment.listener()
            if listener is None:
                listener = LineListener(sys.stdin.buffer)
            else:
                show(f"= listening hands-free: {listener.listener!r}")
        try:
            served = deployment.robot.serve(
                listener, silence_timeout=config.silence_timeout, on_event=show
            )
        finally:
            if owned:
                listener.close()
        show(
            f"= served {plural(served, 'encounter')}; "
            f"{plural(len(learner), 'decision')} in the store"
        )
    except KeyboardInterrupt:
        show("= stopped; the store is closed and will resume")
        status = 130
    finally:
        echo.close()
        if console is not None:
            console.stop()
        deployment.close()
    return status
