"""The testing kit's one exception."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..errors import SpeechBanditError

if TYPE_CHECKING:
    from .report import ConformanceReport

__all__ = ["ConformanceError"]


class ConformanceError(SpeechBanditError, AssertionError):
    """An implementation broke at least one law of a ``check_*`` function.

    An :class:`AssertionError`, so pytest reports it as a failed test; the
    message lists every broken law with the smallest counterexample found, and
    :attr:`report` holds the whole :class:`~speechbandit.testing.ConformanceReport`.
    """

    def __init__(self, report: ConformanceReport) -> None:
        super().__init__(str(report))
        self.report = report
