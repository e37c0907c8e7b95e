"""The console's logic, apart from HTTP: rate an encounter, vote on it, report status.

:class:`Console` wraps a :class:`~speechbandit.Learner` and a
:class:`threading.Lock` that serialises every call on it (the robot's loop,
running in another thread of the same process, takes the same lock). A
rating or a decisive vote reaches the learner at once, durably, before the
call returns.

Examples
--------
>>> import tempfile, pathlib
>>> from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
>>> path = pathlib.Path(tempfile.mkdtemp()) / "mall.db"
>>> learner = Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=2), learn_from="R_c")
>>> console = Console(learner)
>>> with console.lock:
...     decision = learner.decide()
>>> console.rate("entrance", decision.id, "6")["rating"]
6
>>> [console.vote(name, decision.id, True)["decided"] for name in ("A", "B", "C")]
[False, True, True]
>>> sorted(learner.decision(decision.id).rewards)
['R_c', 'R_u', 'rating']
>>> learner.posterior(decision.arm)
Beta(alpha=2.0, beta=1.0)
>>> learner.close()
"""

from __future__ import annotations

import re
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from concurrent.futures import Executor
from datetime import UTC, datetime
from typing import Any, TypeVar

from ..checks import number
from ..errors import InvalidArgumentError
from ..ledger import Decision, Learner
from ..protocols import NO_REWARD
from ..rewards import Ballot, MajorityVote, UserRating
from .audit import logger
from .errors import Refused
from .feed import EncounterFeed, LatestDecision

__all__ = ["Console", "observer_question"]

T = TypeVar("T")

_ID = re.compile(r"[0-9A-Z]{26}")
_RATING = re.compile(r"[0-9]{1,2}")


# What the observers are asked, by the signal their majority is stored as (the paper's
# R_c and R_t; any other signal gets the generic question).
_QUESTIONS: dict[str, dict[str, str]] = {
    "R_c": {
        "reward": "closure (R_c)",
        "en": "Did the visitor close the talk with a farewell or thanks?",
        "ja": "来訪者は別れのあいさつかお礼で会話を終えましたか？",
    },
    "R_t": {
        "reward": "turns (R_t)",
        "en": "Did the visitor take two or more turns in the talk?",
        "ja": "来訪者は2回以上発話しましたか？",
    },
}


def observer_question(signal: str) -> dict[str, str]:
    """What observers voting on ``signal`` are asked, in English and Japanese.

    Examples
    --------
    >>> observer_question("R_t")["reward"]
    'turns (R_t)'
    >>> observer_question("liked")["en"]
    'Was this interaction a success (liked)?'
    """
    known = _QUESTIONS.get(signal)
    if known is not None:
        return dict(known)
    return {
        "reward": signal,
        "en": f"Was this interaction a success ({signal})?",
        "ja": f"この会話は成功でしたか？（{signal}）",
    }


def _decision_id(value: object) -> str:
    if not isinstance(value, str) or _ID.fullmatch(value) is None:
        raise Refused(400, "the decision id is missing or malformed")
    return value


class Console:
    """Ratings and votes for a learner, one at a time under ``lock``.

    Parameters
    ----------
    learner : Learner
        Open for writing.
    lock : threading.Lock, optional
        Held around every call on ``learner``; pass the robot loop's lock.
    feed : EncounterFeed, optional
        The encounter that just ended; :class:`LatestDecision` by default.
    rating : UserRating
        How a 1..scale rating becomes R_u: the raw value is stored as
        ``rating.raw_signal`` and the binary reward as ``rating.signal``.
    votes : MajorityVote
        The observers' vote (3 voters, majority 2, signal ``R_c`` by
        default); its decision is stored under ``votes.signal``, source
        ``"observers"``.
    recent : int
        How many recent rewards :meth:`status` lists.
    executor : concurrent.futures.Executor, optional
        Where calls on ``learner`` run (with ``lock`` held). A SQLite store
        may only be used by the thread that opened it: open the learner in a
        one-thread executor and pass it here (``speechbandit console`` does).
        None runs them in the calling thread.
    vote_timeout : float, optional
        Seconds after its first vote when an undecided ballot (an observer
        missing) is closed by ``votes.tie`` (sent to the learner unless the
        tie rule is ``"no_reward"``). None waits for every observer.
    clock : callable
        Monotonic seconds, for ``vote_timeout``.
    """

    def __init__(
        self,
        learner: Learner,
        lock: threading.Lock | None = None,
        *,
        feed: EncounterFeed | None = None,
        rating: UserRating | None = None,
        votes: MajorityVote | None = None,
        recent: int = 20,
        executor: Executor | None = None,
        vote_timeout: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not isinstance(learner, Learner):
            raise InvalidArgumentError(f"learner must be a Learner, got {learner!r}")
        if learner.readonly:
            raise InvalidArgumentError("the console needs a learner open for writing")
        if feed is not None and not callable(feed):
            raise InvalidArgumentError(f"feed must be callable, got {feed!r}")
        recent = int(number(integer=True, low=0)("recent", recent))
        if vote_timeout is not None:
            vote_timeout = number(low=0, low_open=True)("vote_timeout", vote_timeout)
        self.learner = learner
        self.lock = threading.Lock() if lock is None else lock
        self.feed: EncounterFeed = LatestDecision(learner) if feed is None else feed
        self.rating = UserRating() if rating is None else rating
        self.votes = MajorityVote(3, signal="R_c") if votes is None else votes
        if len({self.rating.raw_signal, self.rating.signal, self.votes.signal}) < 3:
            raise InvalidArgumentError("the rating, R_u and vote signals must differ")
        self.recent = recent
        self.executor = executor
        self._ballots: OrderedDict[str, Ballot] = OrderedDict()
        self._rewarded: set[str] = set()
        self._opened: dict[str, float] = {}
        self.vote_timeout = vote_timeout
        self._clock = clock

    # -- helpers (the lock is held) ------------------------------------------

    def call(self, function: Callable[[], T]) -> T:
        """Run ``function`` (which uses the learner) with the lock held, in the executor."""
        with self.lock:
            if self.executor is None:
                return function()
            return self.executor.submit(function).result()

    def _send(self, did: str, outcome: float) -> None:
        self.learner.reward(did, outcome, signal=self.votes.signal, source="observers")
        self._rewarded.add(did)

    def _expire_ballots(self) -> None:
        if self.vote_timeout is None:
            return
        now = self._clock()
        for did, ballot in list(self._ballots.items()):
            if ballot.closed or now - self._opened.get(did, now) < self.vote_timeout:
                continue
            result = self.votes.decide(ballot)
            if result is not NO_REWARD and did not in self._rewarded:
                try:
                    self._send(did, float(result))
                except InvalidArgumentError as exc:  # expired or decided meanwhile
                    logger.warning("the timed-out vote on %s was not stored: %s", did, exc)

    def _current(self) -> str | None:
        current = self.feed()
        if current is not None and not isinstance(current, str):
            raise InvalidArgumentError(f"the encounter feed returned {current!r}, not an id")
        return current

    def _decision(self, decision_id: str) -> Decision:
        try:
            return self.learner.decision(decision_id)
        except InvalidArgumentError as exc:
            raise Refused(404, "no such decision") from exc

    def _ratable(self, decision: Decision) -> str | None:
        if decision.expired is not None:
            return f"the encounter was closed ({decision.expired}) after the reward timeout"
        if self.rating.raw_signal in decision.rewards or self.rating.signal in decision.rewards:
            return "this encounter is rated already"
        return None

    def _votable(self, decision: Decision) -> str | None:
        ballot = self._ballots.get(decision.id)
        if decision.expired is not None:
            return f"the encounter was closed ({decision.expired}) after the reward timeout"
        if ballot is not None and ballot.closed:
            return "voting on this encounter is over"
        stored = decision.rewards.get(self.votes.signal)
        if ballot is None and stored is not None:
            if stored.source != "observers":
                return self._no_vote_needed(stored.source)
            return "the observers' reward of this encounter is stored already"
        return None

    def _no_vote_needed(self, source: str | None) -> str:
        return (
            f"{self.votes.signal} of this encounter is stored already "
            f"(source: {source or 'unknown'}): no vote is needed"
        )

    # -- what the pages show -------------------------------------------------

    def encounter(self, role: str, who: str) -> dict[str, Any]:
        """The encounter a ``role`` may score now, without its arm (observers are blind)."""
        return self.call(lambda: self._encounter(role, who))

    def _encounter(self, role: str, who: str) -> dict[str, Any]:
        self._expire_ballots()
        current = self._current()
        asks = {} if role == "tablet" else self._asks()
        if current is None:
            return {"encounter": None, "open": False, **asks}
        decision = self._decision(current)
        began = decision.timestamp.isoformat(timespec="seconds")
        if role == "tablet":
            return {"encounter": current, "time": began, "open": self._ratable(decision) is None}
        ballot = self._ballots.get(current)
        votes = {} if ballot is None else ballot.votes
        stored = decision.rewards.get(self.votes.signal)
        # The signal may come from elsewhere (R_c from the transcript): then no vote is needed.
        elsewhere = stored is not None and stored.source != "observers" and ballot is None
        return {
            "encounter": current,
            "time": began,
            "open": self._votable(decision) is None and who not in votes,
            "votes": len(votes),
            "voters": self.votes.voters,
            "voted": who in votes,
            "decided": current in self._rewarded or stored is not None,
            **asks,
            "needed": not elsewhere,
            "why": self._no_vote_needed(stored.source) if elsewhere and stored else None,
        }

    def _asks(self) -> dict[str, Any]:
        return {"signal": self.votes.signal, "question": observer_question(self.votes.signal)}

    def status(self, context: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Posterior per arm, pending decisions and recent rewards, for the operator.

        For a contextual policy (no posterior per arm), ``predictions`` holds
        each arm's predicted success and 95% interval for the visitor mix so
        far, and ``next_visitor`` the same for ``context`` (the operator's
        next visitor) when one is given.
        """
        return self.call(lambda: self._status(context))

    def _predictions(self, context: Mapping[str, Any] | None) -> dict[str, Any] | None:
        from .._predictions import predictions

        try:
            found = predictions(self.learner.policy, context)
        except InvalidArgumentError:  # a context the policy does not know: no prediction
            return None
        if found is None:
            return None
        return {
            "context": dict(found.context),
            "method": found.method,
            "arms": [
                {"arm": name, "probability": p.probability, "interval": [p.low, p.high]}
                for name, p in found.arms.items()
            ],
        }

    def _status(self, context: Mapping[str, Any] | None = None) -> dict[str, Any]:
        now = datetime.now(UTC)
        posteriors = [
            {
                "arm": name,
                "alpha": beta.alpha,
                "beta": beta.beta,
                "mean": beta.mean,
                "interval": list(beta.interval(0.95)),
            }
            for name, beta in self.learner.posteriors().items()
        ]
        pending_ids = self.learner.pending_ids()
        pending = [self.learner.decision(did) for did in pending_ids[-50:]]
        recent: list[dict[str, Any]] = []
        for did in self.learner.decision_ids()[-max(self.recent, 1) * 3 :]:
            decision = self.learner.decision(did)
            for signal, reward in decision.rewards.items():
                recent.append(
                    {
                        "decision": did,
                        "arm": decision.arm.name,
                        "signal": signal,
                        "value": reward.value,
                        "source": reward.source,
                        "time": reward.timestamp.isoformat(timespec="seconds"),
                    }
                )
        recent.sort(key=lambda item: item["time"], reverse=True)
        return {
            "learn_from": self.learner.learn_from,
            "decisions": len(self.learner),
            "posteriors": posteriors,
            "pending_count": len(pending_ids),
            "pending": [
                {
                    "decision": d.id,
                    "arm": d.arm.name,
                    "time": d.timestamp.isoformat(timespec="seconds"),
                    "age": round((now - d.timestamp).total_seconds()),
                }
                for d in reversed(pending)
            ],
            "recent": recent[: self.recent],
            "predictions": self._predictions(None),
            "next_visitor": self._predictions(context) if context else None,
        }

    # -- what the devices post ----------------------------------------------

    def rate(self, who: str, decision_id: object, rating: object) -> dict[str, Any]:
        """Store the tablet's rating of the encounter that just ended (raw and as R_u)."""
        did = _decision_id(decision_id)
        if isinstance(rating, str):
            if _RATING.fullmatch(rating) is None:
                raise Refused(400, f"a rating is a whole number 1..{self.rating.scale}")
            rating = int(rating)
        try:
            value = self.rating.raw(rating)
        except InvalidArgumentError as exc:
            raise Refused(400, str(exc)) from exc
        reward = self.rating.reward(value)
        assert reward is not NO_REWARD
        self.call(lambda: self._rate(did, value, float(reward)))
        return {"decision": did, "rating": value, self.rating.signal: reward, "by": who}

    def _rate(self, did: str, value: int, reward: float) -> None:
        current = self._current()
        if did != current:
            raise Refused(409, "only the encounter that just ended can be rated")
        refusal = self._ratable(self._decision(did))
        if refusal is not None:
            raise Refused(409, refusal)
        try:
            self.learner.reward(did, value, signal=self.rating.raw_signal, source="tablet")
            self.learner.reward(did, reward, signal=self.rating.signal, source="tablet")
        except InvalidArgumentError as exc:
            raise Refused(409, str(exc)) from exc

    def vote(self, who: str, decision_id: object, success: object) -> dict[str, Any]:
        """Cast observer ``who``'s vote; the majority goes to the learner once, at once."""
        did = _decision_id(decision_id)
        if not isinstance(success, bool):
            raise Refused(400, "a vote is success or failure")
        return self.call(lambda: self._vote(who, did, success))

    def _vote(self, who: str, did: str, success: bool) -> dict[str, Any]:
        self._expire_ballots()
        ballot = self._ballots.get(did)
        if ballot is None and did != self._current():
            raise Refused(409, "votes are taken only for the current encounter")
        refusal = self._votable(self._decision(did))
        if refusal is not None:
            raise Refused(409, refusal)
        if ballot is None:
            ballot = self._ballots[did] = self.votes.ballot()
            self._opened[did] = self._clock()
            while len(self._ballots) > 100:
                old, _ = self._ballots.popitem(last=False)
                self._rewarded.discard(old)
                self._opened.pop(old, None)
        try:
            if not ballot.cast(who, success):
                raise Refused(409, "you have voted on this encounter already")
        except InvalidArgumentError as exc:
            raise Refused(409, str(exc)) from exc
        outcome = ballot.outcome
        if len(ballot.votes) == ballot.voters:
            closed = self.votes.decide(ballot)
            outcome = None if closed is NO_REWARD else float(closed)
        learnt = False
        if outcome is not None and did not in self._rewarded:
            try:
                self._send(did, outcome)
            except InvalidArgumentError as exc:
                del ballot.votes[who]
                ballot.closed = False
                raise Refused(409, str(exc)) from exc
            learnt = True
        return {
            "decision": did,
            "votes": len(ballot.votes),
            "voters": ballot.voters,
            "decided": did in self._rewarded,
            "sent": learnt,
            "by": who,
        }
