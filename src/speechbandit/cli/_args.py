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

__all__ = ["positive_number", "whole_number"]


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
