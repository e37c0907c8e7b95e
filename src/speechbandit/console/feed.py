"""Which encounter the tablet and the observers may score now.

The console asks an :class:`EncounterFeed` for the decision id of the
encounter that just ended (or None), with the console's lock held, so the
feed may read the learner. The robot's loop plugs in its own feed (it knows
when a talk ends); without one, :class:`LatestDecision` takes the learner's
most recent decision. Either way the console then checks that the decision
is still open for what is asked: not expired, not yet rated (tablet) or not
yet decided by the observers.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from ..ledger import Learner

__all__ = ["EncounterFeed", "LatestDecision"]


@runtime_checkable
class EncounterFeed(Protocol):
    """A callable returning the id of the encounter that just ended, or None."""

    def __call__(self) -> str | None:
        """The decision id of the encounter to score now, or None if there is none."""
        ...


class LatestDecision:
    """The learner's most recent decision (its id), or None before the first one.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "feed.db"
    >>> with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
    ...     feed = LatestDecision(learner)
    ...     before = feed()
    ...     decision = learner.decide()
    ...     before, feed() == decision.id
    (None, True)
    """

    def __init__(self, learner: Learner) -> None:
        self._learner = learner
        self._count = -1
        self._latest: str | None = None

    def __call__(self) -> str | None:
        """The id of the latest decision (cached until the number of decisions changes)."""
        count = len(self._learner)
        if count != self._count:
            ids = self._learner.decision_ids()
            self._latest = ids[-1] if ids else None
            self._count = count
        return self._latest
