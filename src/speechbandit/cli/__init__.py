"""The ``speechbandit`` command.

One module per command (``demo``, ``run``, ``simulate``, ``report``,
``ledger``, ``console``, ``sota-emulator``), each with a one-line ``HELP`` and
a ``register(subparsers)`` that adds its parser and sets ``handler`` to a
function taking the parsed arguments and returning the exit status. Shared
argument types live in :mod:`speechbandit.cli._args`, the SIGTERM helper in
:mod:`speechbandit.cli._signals`; no command module imports this one.

The modules are light: only the chosen command's parser is built, and its
handler imports the analysis, the console or the robot when it runs, so
``speechbandit --help`` imports none of them.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import SpeechBanditError

__all__ = ["build_parser", "main"]

# Command name -> module, in the order ``--help`` lists them.
_COMMANDS: dict[str, str] = {
    "demo": ".demo",
    "run": ".run",
    "simulate": ".simulate",
    "report": ".report",
    "ledger": ".ledger",
    "console": ".console",
    "sota-emulator": ".sota",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``speechbandit`` parser.

    Parameters
    ----------
    command
        Build only this command's parser in full (the others are listed by
        name and help); ``None`` builds every command's parser.
    """
    parser = argparse.ArgumentParser(
        prog="speechbandit",
        description="A robot learns how to speak, online, from rewards.",
    )
    parser.add_argument("--version", action="version", version=f"speechbandit {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name, module_name in _COMMANDS.items():
        module = importlib.import_module(module_name, __package__)
        if command is None or command == name:
            module.register(subparsers)
        else:
            subparsers.add_parser(name, help=module.HELP)
    return parser


def _chosen(argv: Sequence[str]) -> str:
    """The command named in ``argv`` ('' when none: ``speechbandit --help``)."""
    for arg in argv:
        if not arg.startswith("-"):
            return arg
    return ""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_chosen(arguments))
    args = parser.parse_args(arguments)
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
