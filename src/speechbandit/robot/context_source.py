"""The :class:`ContextSource` protocol, exactly as fixed between the helpers of the second wave.

It belongs in :mod:`speechbandit.context` (the contextual layer); until that
module lands, the robot defines it here. When both exist, this module
should import it from there instead (one definition).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

__all__ = ["ContextSource"]


@runtime_checkable
class ContextSource(Protocol):
    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """The context known now: called with None when a visitor approaches, and again with the
        visitor's first utterance (before the speech style is chosen)."""
        ...
