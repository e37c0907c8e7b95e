"""The field study's rewards: user rating, conversation closure, turns, observer votes.

Each class is a :class:`speechbandit.RewardSource`: ``reward(observation)``
returns a number in [0, 1], or :data:`speechbandit.NO_REWARD` when the
interaction gave nothing to score (the visitor walked away without rating).

Examples
--------
>>> from speechbandit.rewards import ConversationClosure, MinTurns, Turn, UserRating
>>> UserRating().reward(6), UserRating().reward(4)
(1.0, 0.0)
>>> talk = [Turn("robot", "Hello!"), Turn("user", "Where is the pharmacy?"),
...         Turn("robot", "On the second floor."), Turn("user", "Thank you!")]
>>> ConversationClosure().reward(talk), MinTurns(2).reward(talk)
(1.0, 1.0)
"""

from __future__ import annotations

import math
import numbers
import re
import unicodedata
from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import Final, Literal

import attrs

from .checks import check_choice, check_text, number
from .errors import InvalidArgumentError, InvalidStateError, _renamed
from .protocols import NO_REWARD, NoReward

__all__ = [
    "CLOSING_PHRASES",
    "Ballot",
    "CompositeReward",
    "ConversationClosure",
    "GradedRating",
    "MajorityVote",
    "MinTurns",
    "Turn",
    "UserRating",
]

Speaker = Literal["robot", "user"]

#: Farewells and thanks that close a conversation, in English and Japanese.
CLOSING_PHRASES: Final[tuple[str, ...]] = (
    "thank you",
    "thanks",
    "thank u",
    "thx",
    "bye",
    "goodbye",
    "good bye",
    "see you",
    "see ya",
    "have a nice day",
    "ありがとう",
    "ありがと",
    "どうも",
    "サンキュー",
    "さようなら",
    "さよなら",
    "バイバイ",
    "ばいばい",
    "じゃあね",
    "またね",
    "失礼します",
)


def _speaker(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if value not in ("robot", "user"):
        raise InvalidArgumentError(f"a turn's speaker must be 'robot' or 'user', got {value!r}")


def _text(instance: object, attribute: attrs.Attribute[str], value: object) -> None:
    if not isinstance(value, str):
        raise InvalidArgumentError(f"a turn's text must be a string, got {value!r}")


@attrs.frozen
class Turn:
    """One utterance of an interaction: who spoke, and what was said."""

    speaker: Speaker = attrs.field(validator=_speaker)
    text: str = attrs.field(default="", validator=_text)


def _turns(transcript: object) -> list[Turn]:
    """Turns from Turn values or (speaker, text) pairs; "assistant" is the robot."""
    if isinstance(transcript, (str, bytes)) or not isinstance(transcript, Iterable):
        raise InvalidArgumentError(
            f"a transcript must be a sequence of Turn or (speaker, text) pairs, got {transcript!r}"
        )
    turns = []
    for position, item in enumerate(transcript):
        if isinstance(item, Turn):
            turns.append(item)
        elif isinstance(item, (tuple, list)) and len(item) == 2:
            # A Responder's history says "assistant" for the robot, as chat APIs do.
            speaker = "robot" if item[0] == "assistant" else item[0]
            try:
                turns.append(Turn(speaker, item[1]))  # type: ignore[arg-type]  # checked by Turn
            except InvalidArgumentError as exc:
                raise InvalidArgumentError(f"transcript entry {position}: {exc}") from exc
        else:
            raise InvalidArgumentError(
                f"transcript entry {position} must be a Turn or (speaker, text), got {item!r}"
            )
    return turns


class UserRating:
    """R_u: success when the visitor's rating on a ``scale``-point item is >= ``threshold``.

    ``None`` (no rating given) is :data:`NO_REWARD`. The raw rating is a
    signal of its own (``raw_signal``); :meth:`raw` checks and returns it.
    """

    signal: Final = "R_u"
    raw_signal: Final = "rating"

    def __init__(self, scale: int = 7, threshold: int = 6) -> None:
        for name, value in (("scale", scale), ("threshold", threshold)):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise InvalidArgumentError(f"{name} must be a whole number, got {value!r}")
        if scale < 2:
            raise InvalidArgumentError(f"scale must be at least 2, got {scale}")
        if not 1 <= threshold <= scale:
            raise InvalidArgumentError(f"threshold must lie in 1..{scale}, got {threshold}")
        self.scale, self.threshold = int(scale), int(threshold)

    def __repr__(self) -> str:
        return f"UserRating(scale={self.scale}, threshold={self.threshold})"

    def raw(self, rating: object) -> int:
        """The rating as an int in 1..scale, or a clear error."""
        if isinstance(rating, bool) or not isinstance(rating, numbers.Real):
            raise InvalidArgumentError(f"a rating must be a whole number, got {rating!r}")
        value = float(rating)
        if not math.isfinite(value) or value != int(value):
            raise InvalidArgumentError(f"a rating must be a whole number, got {rating!r}")
        if not 1 <= value <= self.scale:
            raise InvalidArgumentError(f"a rating must lie in 1..{self.scale}, got {rating!r}")
        return int(value)

    def reward(self, rating: object) -> float | NoReward:
        """1.0 if ``rating >= threshold``, 0.0 below, NO_REWARD for None."""
        if rating is None:
            return NO_REWARD
        return 1.0 if self.raw(rating) >= self.threshold else 0.0


def _normalise(text: str) -> str:
    return unicodedata.normalize("NFKC", text).casefold()


class ConversationClosure:
    """R_c: success when the visitor closed the talk with a farewell or thanks.

    ``phrases`` are matched case-insensitively, as whole words in scripts
    with spaces and anywhere in Japanese text. Only ``speakers``' turns
    count (by default the visitor's: the robot's own scripted goodbye does
    not show that the visitor closed the conversation). An empty transcript
    is :data:`NO_REWARD`. ``signal`` names the reward it stores (``"R_c"``;
    ``"R_c_transcript"`` when the observers' vote is R_c and this value is
    recorded beside it).
    """

    def __init__(
        self,
        phrases: Iterable[str] = CLOSING_PHRASES,
        *,
        speakers: Iterable[Speaker] = ("user",),
        signal: str = "R_c",
    ) -> None:
        self.signal: str = check_text("signal", signal)
        if isinstance(phrases, str):
            raise InvalidArgumentError("phrases must be a collection of strings, not one string")
        phrase_list = [_normalise(p).strip() for p in phrases if isinstance(p, str)]
        if not phrase_list or any(not p for p in phrase_list):
            raise InvalidArgumentError("phrases must be non-empty strings, at least one")
        self.speakers = frozenset(speakers)
        if not self.speakers or not self.speakers <= {"robot", "user"}:
            raise InvalidArgumentError(f"speakers must be 'robot' and/or 'user', got {speakers!r}")
        patterns = []
        for phrase in phrase_list:
            escaped = re.escape(phrase)
            patterns.append(rf"(?<!\w){escaped}(?!\w)" if phrase.isascii() else escaped)
        self._pattern = re.compile("|".join(patterns))
        self.phrases = tuple(phrase_list)

    def closes(self, text: str) -> bool:
        """Whether ``text`` contains a closing phrase."""
        return self._pattern.search(_normalise(text)) is not None

    def reward(self, transcript: Sequence[Turn] | Sequence[tuple[str, str]]) -> float | NoReward:
        """1.0 if a counted turn holds a closing phrase, else 0.0."""
        turns = _turns(transcript)
        if not turns:
            return NO_REWARD
        closed = any(t.speaker in self.speakers and self.closes(t.text) for t in turns)
        return 1.0 if closed else 0.0


class MinTurns:
    """R_t: success when the talk reached R1 -> U1 -> R2 -> U2 (for ``turns=2``).

    A turn is a contiguous segment of one speaker (the robot speaking twice
    in a row is one turn). Counting starts at the robot's first turn (its
    proximity greeting, R1); success needs ``turns`` robot turns each
    answered by the visitor. An empty turn log is :data:`NO_REWARD`.
    """

    def __init__(self, turns: int = 2, *, signal: str = "R_t") -> None:
        if isinstance(turns, bool) or not isinstance(turns, numbers.Integral) or turns < 1:
            raise InvalidArgumentError(f"turns must be a whole number >= 1, got {turns!r}")
        if not isinstance(signal, str) or not signal:
            raise InvalidArgumentError(f"signal must be a non-empty string, got {signal!r}")
        self.turns: int = int(turns)
        self.signal: str = signal

    def segments(self, transcript: Sequence[Turn] | Sequence[tuple[str, str]]) -> list[Speaker]:
        """The speakers of the turn log's contiguous segments, from the robot's first turn."""
        speakers = [t.speaker for t in _turns(transcript)]
        if "robot" not in speakers:
            return []
        segments: list[Speaker] = []
        for speaker in speakers[speakers.index("robot") :]:
            if not segments or segments[-1] != speaker:
                segments.append(speaker)
        return segments

    def reward(self, transcript: Sequence[Turn] | Sequence[tuple[str, str]]) -> float | NoReward:
        """1.0 if at least ``2 * turns`` alternating segments followed the greeting."""
        if not _turns(transcript):
            return NO_REWARD
        return 1.0 if len(self.segments(transcript)) >= 2 * self.turns else 0.0


TieRule = Literal["no_reward", "failure", "success"]


@attrs.define
class Ballot:
    """The observers' votes on one interaction (see :class:`MajorityVote`)."""

    voters: int
    tie: TieRule
    allowed: frozenset[Hashable] | None = None
    votes: dict[Hashable, bool] = attrs.field(factory=dict)
    closed: bool = False

    def cast(self, voter: Hashable, success: bool) -> bool:
        """Record ``voter``'s vote; False if that voter had voted already (it counts once)."""
        if self.closed:
            raise InvalidArgumentError("this ballot is closed; no more votes are taken")
        if not isinstance(success, bool):
            raise InvalidArgumentError(f"a vote is True (success) or False, got {success!r}")
        if self.allowed is not None and voter not in self.allowed:
            raise InvalidArgumentError(f"{voter!r} is not one of this ballot's observers")
        if voter in self.votes:
            return False
        if len(self.votes) >= self.voters:
            raise InvalidArgumentError(f"all {self.voters} observers have voted already")
        self.votes[voter] = success
        return True

    @property
    def successes(self) -> int:
        """Votes for success so far."""
        return sum(self.votes.values())

    @property
    def outcome(self) -> float | None:
        """1.0 or 0.0 once a majority is certain, else None."""
        needed = self.voters // 2 + 1
        if self.successes >= needed:
            return 1.0
        if len(self.votes) - self.successes >= needed:
            return 0.0
        return None

    def close(self) -> float | NoReward:
        """End the vote (all voted, or time is up): the majority, or the tie rule."""
        self.closed = True
        outcome = self.outcome
        if outcome is not None:
            return outcome
        if self.tie == "success":
            return 1.0
        if self.tie == "failure":
            return 0.0
        return NO_REWARD

    def agreement(self) -> dict[Hashable, bool]:
        """For each voter, whether their vote agreed with the (certain) majority."""
        outcome = self.outcome
        if outcome is None:
            return {}
        return {voter: vote == (outcome == 1.0) for voter, vote in self.votes.items()}


class MajorityVote:
    """Observers' Success/Failure votes, decided by majority (2 of 3 by default).

    The majority decides as soon as it is certain. When a voter is missing
    after the timeout, an undecided ballot follows ``tie``: ``"no_reward"``
    (the default: missing data), ``"failure"`` or ``"success"``. A voter who
    votes twice counts once. :meth:`agreement` is each voter's share of
    votes that agreed with the majority, over every decided ballot.

    Examples
    --------
    >>> vote = MajorityVote(voters=3, signal="R_c")
    >>> ballot = vote.ballot()
    >>> ballot.cast("A", True), ballot.cast("B", True), ballot.outcome
    (True, True, 1.0)
    >>> vote.reward({"A": True, "B": False})
    NO_REWARD
    """

    def __init__(
        self,
        voters: int = 3,
        *,
        signal: str = "R_c",
        tie: TieRule = "no_reward",
        observers: Iterable[Hashable] | None = None,
    ) -> None:
        if isinstance(voters, bool) or not isinstance(voters, numbers.Integral) or voters < 1:
            raise InvalidArgumentError(f"voters must be a whole number >= 1, got {voters!r}")
        if tie not in ("no_reward", "failure", "success"):
            raise InvalidArgumentError(f"tie must be no_reward, failure or success, got {tie!r}")
        if not isinstance(signal, str) or not signal:
            raise InvalidArgumentError(f"signal must be a non-empty string, got {signal!r}")
        self.voters: int = int(voters)
        self.tie: TieRule = tie
        self.signal: str = signal
        self.observers: frozenset[Hashable] | None = (
            None if observers is None else frozenset(observers)
        )
        if self.observers is not None and len(self.observers) < self.voters:
            raise InvalidArgumentError("fewer observers are named than there are voters")
        self._agreed: dict[Hashable, list[int]] = {}

    def ballot(self) -> Ballot:
        """A new, empty ballot for one interaction."""
        return Ballot(self.voters, self.tie, self.observers)

    def decide(self, ballot: Ballot) -> float | NoReward:
        """Close ``ballot``, log each voter's agreement, and return the reward."""
        result = ballot.close()
        for voter, agreed in ballot.agreement().items():
            tally = self._agreed.setdefault(voter, [0, 0])
            tally[0] += int(agreed)
            tally[1] += 1
        return result

    def reward(
        self, votes: Iterable[tuple[Hashable, bool]] | dict[Hashable, bool]
    ) -> float | NoReward:
        """Decide a complete set of votes, as (voter, vote) pairs or a mapping."""
        ballot = self.ballot()
        pairs = votes.items() if isinstance(votes, dict) else votes
        for voter, vote in pairs:
            ballot.cast(voter, vote)
        return self.decide(ballot)

    def agreement(self) -> dict[Hashable, float]:
        """Each voter's share of decided ballots on which they voted with the majority."""
        return {voter: agreed / total for voter, (agreed, total) in self._agreed.items()}


RatingMode = Literal["fraction", "binomial"]


class GradedRating:
    """The visitor's rating itself, not a threshold: ``(rating - 1) / (scale - 1)`` in [0, 1].

    The paper's R_u keeps only ``rating >= 6``; a graded reward keeps the
    whole 7-point answer. Two ways to learn from it:

    - ``mode="fraction"`` (the default): one fractional update with the
      scaled rating (a Beta posterior gains ``r`` successes and ``1 - r``
      failures); this is what the loop and the ledger store.
    - ``mode="binomial"``: the rating as a Beta-Binomial count,
      ``rating - 1`` successes in ``scale - 1`` trials (:meth:`counts`,
      :meth:`updates`), for the simulator and the analysis. A ledger stores
      one learning value per decision, so the loop learns the fraction.

    With ratings of only 1 and ``scale``, the fraction is exactly the binary
    reward (0 or 1).

    Examples
    --------
    >>> graded = GradedRating()
    >>> graded.reward(7), graded.reward(4), graded.reward(1)
    (1.0, 0.5, 0.0)
    >>> graded.counts(5), GradedRating(mode="binomial").updates(3)
    ((4, 6), [1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    """

    raw_signal: Final = "rating"

    def __init__(
        self, scale: int = 7, *, mode: RatingMode = "fraction", signal: str = "R_u_graded"
    ) -> None:
        self.scale: int = int(number(integer=True, low=2, high=100)("scale", scale))
        self.mode: RatingMode = check_choice("mode", mode, ("fraction", "binomial"))
        self.signal: str = check_text("signal", signal)
        self._rating = UserRating(self.scale, self.scale)

    def __repr__(self) -> str:
        return f"GradedRating(scale={self.scale}, mode={self.mode!r}, signal={self.signal!r})"

    def raw(self, rating: object) -> int:
        """The rating as an int in 1..scale, or a clear error."""
        return self._rating.raw(rating)

    def reward(self, rating: object) -> float | NoReward:
        """The scaled rating in [0, 1]; NO_REWARD for None (no rating given)."""
        if rating is None:
            return NO_REWARD
        return (self.raw(rating) - 1) / (self.scale - 1)

    def counts(self, rating: object) -> tuple[int, int]:
        """``(successes, trials)``: ``rating - 1`` of ``scale - 1``."""
        return self.raw(rating) - 1, self.scale - 1

    def updates(self, rating: object) -> list[float]:
        """The rewards to apply for one rating: one fraction, or ``scale - 1`` zeros and ones."""
        if self.mode == "fraction":
            value = self.reward(rating)
            assert not isinstance(value, NoReward)
            return [float(value)]
        successes, trials = self.counts(rating)
        return [1.0] * successes + [0.0] * (trials - successes)


Combine = Literal["weighted", "all", "any"]
Missing = Literal["wait", "skip", "failure"]


class CompositeReward:
    """One reward from several signals: a weighted combination, "all of", or "any of".

    Parameters
    ----------
    weights : mapping of signal to weight
        The signals combined and their (positive) weights, e.g.
        ``{"R_u": 0.5, "R_t": 0.5}``; for ``"all"`` and ``"any"`` the
        weights only name the signals.
    combine : {"weighted", "all", "any"}
        ``"weighted"``: the weighted mean of the values; ``"all"``: their
        minimum (with 0/1 signals: success only if every one succeeded);
        ``"any"``: their maximum (success if one did).
    missing : {"wait", "skip", "failure"}
        What a signal that has not come (absent, None or NO_REWARD) does,
        the caller's choice: ``"wait"`` refuses to combine until every one
        is there (:class:`InvalidStateError`; :meth:`missing` says which);
        ``"skip"`` combines those present (the weights renormalised;
        NO_REWARD if none is); ``"failure"`` counts it as 0.
    signal : str
        The name the combined reward is stored under.

    Examples
    --------
    >>> both = CompositeReward({"R_u": 0.5, "R_t": 0.5})
    >>> both.reward({"R_u": 1.0, "R_t": 0.0})
    0.5
    >>> CompositeReward({"R_c": 1, "R_t": 1}, combine="all").reward({"R_c": 1.0, "R_t": 0.0})
    0.0
    >>> CompositeReward({"R_u": 1, "R_t": 1}, missing="skip").reward({"R_t": 1.0})
    1.0
    >>> both.missing({"R_u": 1.0})
    ('R_t',)
    """

    def __init__(
        self,
        weights: Mapping[str, float],
        *,
        combine: Combine = "weighted",
        missing: Missing = "wait",
        signal: str = "composite",
    ) -> None:
        if not isinstance(weights, Mapping) or not weights:
            raise InvalidArgumentError(
                f"'weights' must map at least one signal to a weight, got {weights!r}"
            )
        positive = number(low=0, low_open=True, high=1e6)
        self.weights: dict[str, float] = {
            check_text("a signal of 'weights'", name): positive(f"weights[{name!r}]", weight)
            for name, weight in weights.items()
        }
        self.combine: Combine = check_choice("combine", combine, ("weighted", "all", "any"))
        self.missing_rule: Missing = check_choice("missing", missing, ("wait", "skip", "failure"))
        self.signal: str = check_text("signal", signal)
        if self.signal in self.weights:
            raise InvalidArgumentError(f"the composite's signal {signal!r} is one of its inputs")

    def __repr__(self) -> str:
        return (
            f"CompositeReward({self.weights!r}, combine={self.combine!r}, "
            f"missing={self.missing_rule!r}, signal={self.signal!r})"
        )

    @property
    def signals(self) -> tuple[str, ...]:
        """The signals combined."""
        return tuple(self.weights)

    def missing(self, values: Mapping[str, object]) -> tuple[str, ...]:
        """The input signals ``values`` lacks (absent, None or NO_REWARD)."""
        return tuple(s for s in self.weights if values.get(s) is None or values[s] is NO_REWARD)

    def reward(self, values: Mapping[str, float | NoReward | None]) -> float | NoReward:
        """Combine the inputs' values (each in [0, 1]) by the rule; see the class docs."""
        if not isinstance(values, Mapping):
            raise InvalidArgumentError(f"'values' must map signals to values, got {values!r}")
        absent = self.missing(values)
        if absent and self.missing_rule == "wait":
            raise InvalidStateError(
                f"the composite {self.signal} waits for {', '.join(absent)} (missing='wait')"
            )
        unit = number(low=0, high=1)
        present: dict[str, float] = {}
        for name in self.weights:
            if name in absent:
                if self.missing_rule == "failure":
                    present[name] = 0.0
                continue
            present[name] = unit(f"values[{name!r}]", values[name])
        if not present:
            return NO_REWARD
        if self.combine == "all":
            return min(present.values())
        if self.combine == "any":
            return max(present.values())
        total = sum(self.weights[name] for name in present)
        return sum(self.weights[name] * value for name, value in present.items()) / total


__getattr__ = _renamed(__name__, "PendingSignalsError")
