"""Argument types shared by the ``speechbandit`` commands.

Each is an argparse ``type=``: it turns the text of an option into a value or
raises :class:`argparse.ArgumentTypeError`, which argparse reports with the
option's name (``argument --seed: must be a whole number >= 0, got '-1'``).

Examples
--------
>>> whole_number("3")
3
>>> positive_number("0")
Traceback (most recent call last):
...
argparse.ArgumentTypeError: must be a whole number >= 1, got 0
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from typing import Any

__all__ = [
    "DeprecatedAlias",
    "HelpFormatter",
    "Parser",
    "plural",
    "port_number",
    "positive_number",
    "probability",
    "whole_number",
]


def whole_number(text: str, minimum: int = 0) -> int:
    """An argparse type: a whole number >= ``minimum``, with a readable error."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}, got {text}")
    return value


def positive_number(text: str) -> int:
    """An argparse type: a whole number >= 1."""
    return whole_number(text, minimum=1)


def probability(text: str) -> float:
    """An argparse type: a number in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a probability in [0, 1], got {text!r}") from None
    if not 0.0 <= value <= 1.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"must be a probability in [0, 1], got {text}")
    return value


def port_number(text: str) -> int:
    """An argparse type: a TCP port, 0 to 65535 (0: any free one)."""
    value = whole_number(text)
    if value > 65535:
        raise argparse.ArgumentTypeError(f"must be a port number in 0..65535, got {text}")
    return value


class HelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to the help of every option that takes a value and has one.

    A default of ``None`` is not shown, nor one the help text states itself: the
    help says what happens without the option.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        takes_value = action.nargs != 0
        if (
            takes_value
            and action.option_strings
            and action.default is not None
            and action.default is not argparse.SUPPRESS
            and not action.required
            and "default" not in text
        ):
            text += " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """The ``speechbandit`` parsers: :class:`HelpFormatter` unless told otherwise."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def plural(count: int, noun: str, plural_noun: str | None = None) -> str:
    """``count`` and ``noun``, pluralised: ``plural(1, "decision")`` is ``'1 decision'``.

    Examples
    --------
    >>> plural(1, "decision"), plural(0, "decision"), plural(2, "replication")
    ('1 decision', '0 decisions', '2 replications')
    >>> plural(3, "reply", "replies")
    '3 replies'
    """
    word = noun if count == 1 else (plural_noun or noun + "s")
    return f"{count} {word}"


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option, kept one release: it warns, then acts as ``new``.

    ``add_argument("--cold-start", dest="pulls_per_arm", action=DeprecatedAlias,
    new="--pulls-per-arm", type=whole_number)``: hidden from ``--help``; using it
    prints one warning line on stderr and issues a :class:`DeprecationWarning`.
    """

    def __init__(self, option_strings: Sequence[str], dest: str, *, new: str, **kwargs: Any):
        kwargs.setdefault("default", argparse.SUPPRESS)
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)
        self.new = new

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        message = f"{option_string} is deprecated and goes in the next release: use {self.new}"
        warnings.warn(message, DeprecationWarning, stacklevel=2)
        print(f"speechbandit: warning: {message}", file=sys.stderr)
        setattr(namespace, self.dest, values)
