"""The study's reward definitions on hand-written transcripts, turn logs and votes."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import (
    NO_REWARD,
    SPEECH_ARMS,
    InvalidArgumentError,
    RewardSource,
    ThompsonSampling,
)
from speechbandit.errors import InvalidStateError
from speechbandit.protocols import NoReward
from speechbandit.rewards import (
    CompositeReward,
    ConversationClosure,
    GradedRating,
    MajorityVote,
    MinTurns,
    Turn,
    UserRating,
)


def test_every_reward_is_a_reward_source() -> None:
    """Each reward class satisfies the RewardSource protocol with its signal name."""
    sources = [
        UserRating(),
        ConversationClosure(),
        MinTurns(2),
        MajorityVote(signal="R_t"),
        GradedRating(),
        CompositeReward({"R_u": 1}),
        ConversationClosure(signal="R_c_transcript"),
    ]
    assert all(isinstance(s, RewardSource) for s in sources)
    assert [s.signal for s in sources] == [
        "R_u",
        "R_c",
        "R_t",
        "R_t",
        "R_u_graded",
        "composite",
        "R_c_transcript",
    ]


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


SIGNAL_NAMES = st.sampled_from(["R_u", "R_c", "R_t", "liked", "smiled"])
UNIT = st.floats(0, 1)


@given(
    signal=SIGNAL_NAMES,
    value=UNIT,
    combine=st.sampled_from(["weighted", "all", "any"]),
    missing=st.sampled_from(["wait", "skip", "failure"]),
    others=st.dictionaries(st.sampled_from(["x", "y"]), UNIT, max_size=2),
)
def test_a_composite_of_one_signal_with_weight_one_is_that_signal(
    signal: str, value: float, combine: str, missing: str, others: dict[str, float]
) -> None:
    """Whatever the rule, one signal weighted 1 gives back its value; other signals are ignored."""
    composite = CompositeReward({signal: 1.0}, combine=combine, missing=missing)  # type: ignore[arg-type]
    assert composite.reward({signal: value, **others}) == value


@given(values=st.dictionaries(SIGNAL_NAMES, UNIT, min_size=1), weights=st.data())
def test_composite_rules_bound_the_inputs(values: dict[str, float], weights: st.DataObject) -> None:
    """A weighted mean lies between all-of (min) and any-of (max)."""
    chosen = {s: weights.draw(st.floats(0.01, 10)) for s in values}
    weighted = CompositeReward(chosen).reward(values)
    low = CompositeReward(chosen, combine="all").reward(values)
    high = CompositeReward(chosen, combine="any").reward(values)
    assert isinstance(weighted, float) and isinstance(low, float) and isinstance(high, float)
    assert low - 1e-12 <= weighted <= high + 1e-12


def test_missing_signals_wait_skip_or_fail_as_the_caller_says() -> None:
    """wait refuses and names the signal; skip renormalises; failure counts 0; none is NO_REWARD."""
    weights = {"R_u": 3.0, "R_t": 1.0}
    with pytest.raises(InvalidStateError, match="R_u"):
        CompositeReward(weights).reward({"R_t": 1.0, "R_u": None})
    assert CompositeReward(weights, missing="skip").reward({"R_t": 1.0, "R_u": NO_REWARD}) == 1.0
    assert CompositeReward(weights, missing="failure").reward({"R_t": 1.0}) == 0.25
    assert CompositeReward(weights, missing="skip").reward({}) is NO_REWARD
    assert CompositeReward(weights, combine="any").reward({"R_u": 0.0, "R_t": 1.0}) == 1.0
    for bad in ({}, {"R_u": 0}, {"R_u": -1}, {"R_u": True}, {"": 1}):
        with pytest.raises(InvalidArgumentError):
            CompositeReward(bad)  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="combine"):
        CompositeReward(weights, combine="most")  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="values\\['R_t'\\]"):
        CompositeReward(weights).reward({"R_u": 1.0, "R_t": 6})
    with pytest.raises(InvalidArgumentError, match="one of its inputs"):
        CompositeReward(weights, signal="R_u")


@given(ratings=st.lists(st.sampled_from([1, 7]), max_size=40), seed=st.integers(0, 2**16))
def test_graded_and_binary_rewards_give_the_same_posterior_on_ratings_of_1_and_7(
    ratings: list[int], seed: int
) -> None:
    """With only 1s and 7s the scaled rating is the binary R_u: the posteriors are equal.

    In binomial mode each rating counts as six trials, all successes or all
    failures: the same posterior as six binary updates.
    """
    binary = ThompsonSampling(SPEECH_ARMS, seed=seed)
    graded = ThompsonSampling(SPEECH_ARMS, seed=seed)
    binomial = ThompsonSampling(SPEECH_ARMS, seed=seed)
    sixfold = ThompsonSampling(SPEECH_ARMS, seed=seed)
    rating, fraction, counts = UserRating(), GradedRating(), GradedRating(mode="binomial")
    for index, value in enumerate(ratings):
        arm = SPEECH_ARMS[index % len(SPEECH_ARMS)]
        reward = rating.reward(value)
        assert not isinstance(reward, NoReward)
        binary.update(arm, reward)
        for update in fraction.updates(value):
            graded.update(arm, update)
        for update in counts.updates(value):
            binomial.update(arm, update)
        for _ in range(6):
            sixfold.update(arm, reward)
    assert graded.posteriors() == binary.posteriors()
    assert binomial.posteriors() == sixfold.posteriors()


def test_graded_rating_scales_and_checks_its_ratings() -> None:
    """Ratings map to (r - 1) / (scale - 1); out-of-scale and bad values are refused."""
    assert [GradedRating(5).reward(r) for r in range(1, 6)] == [0.0, 0.25, 0.5, 0.75, 1.0]
    assert GradedRating().reward(None) is NO_REWARD
    assert GradedRating().counts(7) == (6, 6)
    for bad in (0, 8, 2.5, "7", True):
        with pytest.raises(InvalidArgumentError):
            GradedRating().reward(bad)
    for kwargs in ({"scale": 1}, {"scale": True}, {"mode": "beta"}, {"signal": ""}):
        with pytest.raises(InvalidArgumentError):
            GradedRating(**kwargs)  # type: ignore[arg-type]
