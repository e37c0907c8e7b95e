"""The one SIGTERM helper of the ``speechbandit`` commands.

A long-running command (``run``, ``console``, ``sota-emulator``) treats
SIGTERM like Ctrl-C: a :class:`KeyboardInterrupt` raised in the main thread,
so the same ``except KeyboardInterrupt`` closes the store (or the emulator)
and chooses the exit status.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

__all__ = ["Terminated", "sigterm_as_interrupt"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C."""


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated()


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` (a ``KeyboardInterrupt``).

    The previous handler is restored on the way out. Call it from the main thread.

    Examples
    --------
    >>> import os, signal
    >>> with sigterm_as_interrupt():
    ...     try:
    ...         os.kill(os.getpid(), signal.SIGTERM)
    ...         signal.pause()  # not reached: the handler raises first
    ...     except KeyboardInterrupt as exc:
    ...         print(type(exc).__name__)
    Terminated
    """
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
