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
import os
import re
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import SpeechBanditError
from ._args import Parser

__all__ = ["build_parser", "main"]

# Command name -> module, in the order ``--help`` lists them.
_COMMANDS: dict[str, str] = {
    "demo": ".demo",
    "run": ".run",
    "simulate": ".simulate",
    "sweep": ".sweep",
    "schedule": ".schedule",
    "report": ".report",
    "ledger": ".ledger",
    "console": ".console",
    "sota-emulator": ".sota",
    "fleet": ".fleet",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``speechbandit`` parser.

    Parameters
    ----------
    command
        Build only this command's parser in full (the others are listed by
        name and help); ``None`` builds every command's parser.
    """
    parser = Parser(
        prog="speechbandit",
        description="A robot learns how to speak, online, from rewards.",
    )
    parser.add_argument("--version", action="version", version=f"speechbandit {__version__}")
    subparsers = parser.add_subparsers(title="commands", metavar="COMMAND")
    for name, module_name in _COMMANDS.items():
        module = importlib.import_module(module_name, __package__)
        summary = getattr(module, "HELP", None)  # a module without one is always built
        if command is None or command == name or summary is None:
            module.register(subparsers)
        else:
            subparsers.add_parser(name, help=summary)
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
    except BrokenPipeError:
        # The reader closed early (``speechbandit ledger show ... | head``): what it
        # wanted it has; end quietly, and stop the interpreter flushing into the pipe.
        _silence_stdout()
        return 0
    except (SpeechBanditError, OSError) as exc:
        # Bad input and unusable paths are the user's to fix, not tracebacks.
        print(f"speechbandit: error: {_describe(exc, parser, args)}", file=sys.stderr)
        return 1
    return status


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is not a file (captured in a test)
        pass


def _describe(exc: BaseException, parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """The error's message, led by the option (or argument) it is about.

    Errors raised below the command line speak of Python arguments and files
    (``forgetting must be in (0, 1]``, ``no such file: x.csv``); the user typed
    options, so the one whose name or file the message mentions is named first, as
    argparse names it (``argument --forgetting: ...``).
    """
    message = str(exc)
    if isinstance(exc, OSError) and exc.filename is not None:
        message = f"{exc.filename}: {exc.strerror or exc}"
    if re.search(r"(^|[\s(])--[a-z]", message):
        return message  # names its option already
    option = _option_for(parser, args, message)
    return f"argument {option}: {message}" if option else message


def _option_for(parser: argparse.ArgumentParser, args: argparse.Namespace, message: str) -> str:
    """The option (``--store``) or argument (``INPUT``) ``message`` is about, else ''."""
    by_value = by_name = ""
    for action in _actions(parser):
        if not hasattr(args, action.dest) or action.dest in ("help", "handler"):
            continue
        shown = max(action.option_strings, key=len) if action.option_strings else action.metavar
        shown = str(shown or action.dest)
        given = getattr(args, action.dest)
        values = given if isinstance(given, list) else [given]  # nargs="+" gives a list
        for value in values:
            if not isinstance(value, (str, os.PathLike)):
                continue
            text = os.fspath(value)
            if len(text) >= 3 and ("/" in text or "." in text) and text in message:
                by_value = by_value or shown
        names = {action.dest, action.dest.replace("_", " ")}
        if any(re.search(rf"(?<![\w-]){re.escape(n)}(?![\w-])", message) for n in names):
            by_name = by_name or shown
    return by_value or by_name


def _actions(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    found: list[argparse.Action] = []
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                found += _actions(sub)
        else:
            found.append(action)
    return found
