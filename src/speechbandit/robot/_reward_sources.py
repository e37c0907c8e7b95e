"""The robot's reward sources: checked once when it is made, and what they give.

:func:`check_sources`, :func:`check_composites` and :func:`check_reachable`
check the transcript, tablet, observer and composite sources a
:class:`~speechbandit.robot.Robot` is given; :class:`RecordedReward` and
:class:`VoteOutcome` are what they produce, and ``_PendingBallot`` an
observed signal's ballot until it is decided. Re-exported by
:mod:`speechbandit.robot.robot`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import attrs

from ..checks import check_text
from ..errors import InvalidArgumentError
from ..protocols import NoReward
from ..rewards import (
    Ballot,
    CompositeReward,
    ConversationClosure,
    GradedRating,
    MajorityVote,
    MinTurns,
    UserRating,
)

__all__ = ["RecordedReward", "VoteOutcome", "check_composites", "check_reachable", "check_sources"]


@attrs.frozen
class RecordedReward:
    """A reward the robot handed to the ledger: for :meth:`Robot.observe_rewards`."""

    decision_id: str
    signal: str
    value: float
    #: Who or what gave it (``"tablet"``, ``"observers"``, ``"transcript"``...).
    source: str | None
    #: False: the same value was already stored (a duplicate delivery; nothing changed).
    stored: bool
    #: Whether it is the signal the policy learns from.
    learnt: bool


@attrs.frozen
class VoteOutcome:
    """What one observer's vote (or a vote timeout) did to its ballot."""

    decision_id: str
    signal: str
    #: False: this voter had voted already (the vote counts once).
    counted: bool
    #: Votes cast so far.
    votes: int
    #: Whether the ballot is decided (a certain majority, all voted, or timed out).
    decided: bool
    #: The reward stored once decided: 1.0 or 0.0, or NO_REWARD for an undecided tie;
    #: None while the ballot is still open.
    reward: float | NoReward | None


@attrs.define
class _PendingBallot:
    """An observed signal's ballot for one encounter, until it is decided."""

    ballot: Ballot
    #: When the encounter closed (monotonic seconds); None while it is open.
    closed_at: float | None = None


def check_sources(
    closure: ConversationClosure | None,
    min_turns: MinTurns | None,
    rating: UserRating | GradedRating | None,
    observers: Sequence[MajorityVote],
) -> dict[str, MajorityVote]:
    if closure is not None and not isinstance(closure, ConversationClosure):
        raise InvalidArgumentError(f"'closure' must be a ConversationClosure, got {closure!r}")
    if min_turns is not None and not isinstance(min_turns, MinTurns):
        raise InvalidArgumentError(f"'min_turns' must be a MinTurns, got {min_turns!r}")
    if rating is not None and not isinstance(rating, (UserRating, GradedRating)):
        raise InvalidArgumentError(
            f"'rating' must be a UserRating or a GradedRating, got {rating!r}"
        )
    if isinstance(rating, GradedRating) and rating.mode == "binomial":
        raise InvalidArgumentError(
            "the ledger learns one value per decision: give the loop "
            "GradedRating(mode='fraction'); the binomial count is for the simulator"
        )
    signals = [s.signal for s in (closure, min_turns) if s is not None]
    if rating is not None:
        signals += [rating.signal, rating.raw_signal]
    voted: dict[str, MajorityVote] = {}
    for vote in observers:
        if not isinstance(vote, MajorityVote):
            raise InvalidArgumentError(f"'observers' must be MajorityVote values, got {vote!r}")
        signals.append(vote.signal)
        voted[vote.signal] = vote
    duplicated = sorted({s for s in signals if signals.count(s) > 1})
    if duplicated:
        raise InvalidArgumentError(
            f"reward signal(s) {', '.join(duplicated)} would come from two sources; "
            "give each signal one source (a transcript-computed value beside the "
            "observers' needs its own signal name, e.g. MinTurns(signal='R_t_transcript'))"
        )
    return voted


def check_composites(
    observers: Mapping[str, MajorityVote],
    composites: Sequence[CompositeReward],
    closure: ConversationClosure | None,
    min_turns: MinTurns | None,
    rating: UserRating | GradedRating | None,
) -> tuple[CompositeReward, ...]:
    taken = {s.signal for s in (closure, min_turns, rating) if s is not None} | set(observers)
    if rating is not None:
        taken.add(rating.raw_signal)
    checked: list[CompositeReward] = []
    for composite in composites:
        if not isinstance(composite, CompositeReward):
            raise InvalidArgumentError(
                f"'composites' must be CompositeReward values, got {composite!r}"
            )
        if composite.signal in taken:
            raise InvalidArgumentError(
                f"reward signal {composite.signal} would come from two sources; "
                "give the composite a signal of its own"
            )
        taken.add(composite.signal)
        checked.append(composite)
    return tuple(checked)


def check_reachable(
    observers: Mapping[str, MajorityVote],
    composites: Sequence[CompositeReward],
    learn_from: str,
    external_signals: Iterable[str],
    closure: ConversationClosure | None,
    min_turns: MinTurns | None,
    rating: UserRating | GradedRating | None,
) -> tuple[str, ...]:
    """The declared external signals; refuses a ``learn_from`` nothing would give."""
    if isinstance(external_signals, str) or not isinstance(external_signals, Iterable):
        raise InvalidArgumentError(
            f"'external_signals' must be a list of signal names, got {external_signals!r}"
        )
    external = tuple(check_text("external_signals", s) for s in external_signals)
    given = [s.signal for s in (closure, min_turns) if s is not None]
    if rating is not None:
        given += [rating.signal, rating.raw_signal]
    given += [*observers, *(c.signal for c in composites)]
    if learn_from in given or learn_from in external:
        return external
    raise InvalidArgumentError(
        f"the learner learns from {learn_from!r}, which none of this robot's sources "
        f"gives (they give {', '.join(given) or 'nothing'}): the policy would never "
        f"learn; fix learn_from, add the source, or declare a signal fed from "
        f"elsewhere with external_signals=[{learn_from!r}]"
    )
