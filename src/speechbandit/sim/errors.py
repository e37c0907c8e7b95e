"""The simulation layer's exceptions (drawn in the tree of :mod:`speechbandit.errors`)."""

from __future__ import annotations

from ..errors import SpeechBanditError

__all__ = ["SchedulerError"]


class SchedulerError(SpeechBanditError):
    """A sweep's Dask cluster could not be started or reached (not bad input: nothing ran)."""
