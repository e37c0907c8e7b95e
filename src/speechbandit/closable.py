"""The base class of everything that holds a resource and must be closed."""

from __future__ import annotations

from types import TracebackType
from typing import Self

__all__ = ["Closable"]


class Closable:
    """Owns ``with`` for its subclasses, which write only :meth:`close`.

    ``__enter__`` returns the object itself and ``__exit__`` closes it, even
    when the block raised. ``close`` must be idempotent: a second call does
    nothing.

    Examples
    --------
    >>> class Port(Closable):
    ...     closed = False
    ...     def close(self) -> None:
    ...         self.closed = True
    >>> with Port() as port:
    ...     pass
    >>> port.closed
    True
    """

    def close(self) -> None:
        """Release what the object holds; calling it again does nothing."""
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
