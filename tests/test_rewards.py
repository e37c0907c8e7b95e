"""The study's reward definitions on hand-written transcripts, turn logs and votes."""

from __future__ import annotations

import pytest

from speechbandit import NO_REWARD, InvalidArgumentError, RewardSource
from speechbandit.rewards import ConversationClosure, MajorityVote, MinTurns, Turn, UserRating


def test_every_reward_is_a_reward_source() -> None:
    """Each reward class satisfies the RewardSource protocol with its signal name."""
    sources = [UserRating(), ConversationClosure(), MinTurns(2), MajorityVote(signal="R_t")]
    assert all(isinstance(s, RewardSource) for s in sources)
    assert [s.signal for s in sources] == ["R_u", "R_c", "R_t", "R_t"]


@pytest.mark.parametrize(("rating", "reward"), [(1, 0.0), (5, 0.0), (6, 1.0), (7, 1.0), (6.0, 1.0)])
def test_user_rating_threshold(rating: float, reward: float) -> None:
    """R_u is success for ratings >= 6 on the 7-point scale."""
    assert UserRating().reward(rating) == reward
    assert UserRating().raw(rating) == int(rating)


def test_user_rating_missing_and_custom_scale() -> None:
    """No rating is NO_REWARD; scale and threshold are configurable."""
    assert UserRating().reward(None) is NO_REWARD
    assert UserRating(scale=5, threshold=4).reward(4) == 1.0


@pytest.mark.parametrize("bad", [0, 8, 5.5, float("nan"), float("inf"), "6", True, [6]])
def test_user_rating_rejects_bad_ratings(bad: object) -> None:
    """Ratings outside the scale, fractional, NaN, text or booleans are clear errors."""
    with pytest.raises(InvalidArgumentError):
        UserRating().reward(bad)


def test_user_rating_rejects_bad_configuration() -> None:
    """A scale below 2 or a threshold outside it is an error."""
    for options in ({"scale": 1}, {"threshold": 0}, {"threshold": 8}, {"scale": 7.5}):
        with pytest.raises(InvalidArgumentError):
            UserRating(**options)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("last", "closed"),
    [
        ("Thank you!", 1.0),
        ("ok, bye", 1.0),
        ("THANKS a lot", 1.0),
        ("ありがとうございました", 1.0),
        ("じゃあ、さようなら", 1.0),
        ("a farewell without thanks: goodbye", 1.0),
        ("where is the byway?", 0.0),  # "bye" only as a whole word
        ("hmm", 0.0),
    ],
)
def test_closure_phrases(last: str, closed: float) -> None:
    """R_c finds farewells and thanks in English and Japanese, as whole words in English."""
    talk = [("robot", "Hello!"), ("user", "Where is the toilet?"), ("user", last)]
    assert ConversationClosure().reward(talk) == closed


def test_closure_counts_the_visitor_only_by_default() -> None:
    """The robot's own goodbye does not count, unless the robot is named among speakers."""
    talk = [Turn("robot", "Hello!"), Turn("user", "hi"), Turn("robot", "Goodbye!")]
    assert ConversationClosure().reward(talk) == 0.0
    assert ConversationClosure(speakers=("robot", "user")).reward(talk) == 1.0
    assert ConversationClosure(["cheers"]).reward([("user", "Cheers!")]) == 1.0
    assert ConversationClosure().reward([]) is NO_REWARD


def test_closure_rejects_bad_input() -> None:
    """Malformed transcripts and configurations are clear errors."""
    with pytest.raises(InvalidArgumentError):
        ConversationClosure().reward("thank you")  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        ConversationClosure().reward([("visitor", "thanks")])
    with pytest.raises(InvalidArgumentError):
        ConversationClosure().reward([("user",)])  # type: ignore[list-item]
    with pytest.raises(InvalidArgumentError):
        ConversationClosure("thanks")
    with pytest.raises(InvalidArgumentError):
        ConversationClosure(speakers=("crowd",))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("log", "success"),
    [
        (["robot", "user", "robot", "user"], 1.0),
        (["robot", "robot", "user", "robot", "user"], 1.0),  # two robot lines are one turn
        (["robot", "user", "user", "robot", "robot", "user"], 1.0),
        (["robot", "user", "robot"], 0.0),  # the visitor never answered R2
        (["robot", "robot", "robot"], 0.0),  # the visitor never answered at all
        (["user", "robot", "user", "robot"], 0.0),  # counting starts at the greeting R1
        (["user", "user"], 0.0),
    ],
)
def test_min_turns(log: list[str], success: float) -> None:
    """R_t needs R1 -> U1 -> R2 -> U2 with contiguous speaker segments as turns."""
    assert MinTurns(2).reward([(speaker, "...") for speaker in log]) == success


def test_min_turns_other_counts_and_empty_log() -> None:
    """MinTurns(n) needs n answered robot turns; an empty log is NO_REWARD."""
    log = [("robot", "hi"), ("user", "hi")]
    assert MinTurns(1).reward(log) == 1.0 and MinTurns(3).reward(log) == 0.0
    assert MinTurns(2).reward([]) is NO_REWARD
    for bad in (0, -1, 1.5, True):
        with pytest.raises(InvalidArgumentError):
            MinTurns(bad)  # type: ignore[arg-type]


def test_majority_decides_once_certain() -> None:
    """Two of three votes decide; a third cannot change a certain majority."""
    ballot = MajorityVote().ballot()
    assert ballot.cast("A", False) and ballot.outcome is None
    ballot.cast("B", False)
    assert ballot.outcome == 0.0
    ballot.cast("C", True)
    assert ballot.outcome == 0.0


def test_missing_voter_leaves_a_tie_as_no_reward_unless_configured() -> None:
    """A 1-1 ballot closed at the timeout is NO_REWARD, or the configured tie outcome."""
    assert MajorityVote().reward({"A": True, "B": False}) is NO_REWARD
    assert MajorityVote(tie="failure").reward({"A": True, "B": False}) == 0.0
    assert MajorityVote(tie="success").reward([("A", True)]) == 1.0


def test_a_voter_voting_twice_counts_once() -> None:
    """A second vote by the same voter is ignored, even if it differs."""
    ballot = MajorityVote().ballot()
    assert ballot.cast("A", True) is True
    assert ballot.cast("A", False) is False
    assert ballot.votes == {"A": True}


def test_agreement_per_voter_is_logged() -> None:
    """Each voter's share of agreeing with the majority accumulates over decided ballots."""
    vote = MajorityVote()
    vote.reward({"A": True, "B": True, "C": False})
    vote.reward({"A": False, "B": False, "C": False})
    vote.reward({"A": True, "C": False})  # undecided: not counted
    assert vote.agreement() == {"A": 1.0, "B": 1.0, "C": 0.5}


def test_ballot_rejects_bad_votes() -> None:
    """Non-boolean votes, unknown observers, extra voters and closed ballots are errors."""
    vote = MajorityVote(observers=["A", "B", "C"])
    ballot = vote.ballot()
    with pytest.raises(InvalidArgumentError):
        ballot.cast("A", 1)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError):
        ballot.cast("Z", True)
    open_ballot = MajorityVote(voters=1).ballot()
    open_ballot.cast("A", True)
    with pytest.raises(InvalidArgumentError):
        open_ballot.cast("B", True)
    vote.decide(ballot)
    with pytest.raises(InvalidArgumentError):
        ballot.cast("B", True)
    for options in ({"voters": 0}, {"tie": "coin"}, {"observers": ["A"]}, {"signal": ""}):
        with pytest.raises(InvalidArgumentError):
            MajorityVote(**options)  # type: ignore[arg-type]


def test_a_responders_history_is_a_transcript() -> None:
    """(role, text) pairs from a chat history count "assistant" as the robot."""
    history = [("assistant", "Hello!"), ("user", "Where is the exit?")]
    history += [("assistant", "Over there."), ("user", "thanks, bye")]
    assert MinTurns(2).reward(history) == 1.0
    assert ConversationClosure().reward(history) == 1.0
