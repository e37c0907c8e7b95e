"""The ``speechbandit`` command.

Each subcommand lives in its own module with a ``register(subparsers)``
function that adds its parser and sets ``handler`` to a function taking the
parsed arguments and returning the exit status.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from . import __version__
from .errors import SpeechBanditError

# Modules that add subcommands, in the order ``--help`` lists them.
_SUBCOMMANDS: tuple[str, ...] = (
    ".cli_demo",
    ".cli_run",
    ".cli_simulate",
    ".cli_report",
    ".cli_ledger",
    ".cli_console",
    ".cli_sota",
)


def whole_number(text: str, minimum: int = 0) -> int:
    """An argparse type: a whole number >= ``minimum``, with a readable error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="speechbandit",
        description="A robot learns how to speak, online, from rewards.",
    )
    parser.add_argument("--version", action="version", version=f"speechbandit {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name in _SUBCOMMANDS:
        importlib.import_module(name, __package__).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    try:
        status: int = handler(args)
    except (SpeechBanditError, OSError) as exc:
        # Bad input and unusable paths are the user's to fix, not tracebacks.
        print(f"speechbandit: error: {exc}", file=sys.stderr)
        return 1
    return status


if __name__ == "__main__":
    sys.exit(main())
