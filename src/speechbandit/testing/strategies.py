"""Hypothesis strategies for what speechbandit works with: arms, posteriors, rewards, contexts.

Use them to test your own policy, reward source or robot loop the way
speechbandit tests its own (the project's tests import them from here).

Examples
--------
>>> from hypothesis import given
>>> from speechbandit.testing import strategies as sbst
>>> @given(sbst.arm_sets(), sbst.reward_streams(kind="binary", max_size=5))
... def test_rewards_fit(arms, stream):
...     assert all(r is sbst.NO_REWARD or r in (0.0, 1.0) for r in stream)
>>> test_rewards_fit()
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any, Literal, Protocol

import attrs
from hypothesis import strategies as st

from .._deprecated import renamed_names
from ..arms import RATES, VERBOSITIES, Arm, NamedArm, SpeechArm, arm_grid
from ..beta import Beta
from ..errors import InvalidArgumentError
from ..protocols import NO_REWARD, NoReward
from ..rewards import CLOSING_PHRASES, Turn

__all__ = [
    "NO_REWARD",
    "Decide",
    "LedgerStep",
    "Restore",
    "RewardStep",
    "Timeout",
    "arm_grids",
    "arm_names",
    "arm_sets",
    "bad_rewards",
    "beta_parameters",
    "beta_states",
    "contexts",
    "forgetting_factors",
    "ledger_steps",
    "priors",
    "reward_streams",
    "rewards",
    "transcripts",
]

# -- arms ----------------------------------------------------------------------

_NAME_ALPHABET = "abcdefghijklmnopqrstuvwxyzABCDEFGH0123456789-_"


def arm_names() -> st.SearchStrategy[str]:
    """Arm names: short, non-empty, of letters, digits, ``-`` and ``_``."""
    return st.text(_NAME_ALPHABET, min_size=1, max_size=6)


@st.composite
def arm_sets(draw: st.DrawFn, min_size: int = 1, max_size: int = 8) -> list[Arm]:
    """Lists of :class:`~speechbandit.NamedArm` with unique names."""
    names = draw(st.lists(arm_names(), min_size=min_size, max_size=max_size, unique=True))
    return [NamedArm(name) for name in names]


@st.composite
def arm_grids(draw: st.DrawFn) -> tuple[SpeechArm, ...]:
    """Speech-style grids (:func:`~speechbandit.arm_grid`): a non-empty subset of the
    study's rates times a non-empty subset of its verbosities, sometimes with a new level."""
    rates = draw(st.lists(st.sampled_from(RATES), min_size=1, max_size=3, unique=True))
    verbosities = draw(st.lists(st.sampled_from(VERBOSITIES), min_size=1, unique=True))
    if draw(st.booleans()):
        rates.append("faster")
    return arm_grid(rates, verbosities)


# -- posteriors ----------------------------------------------------------------

#: A Beta parameter, from tiny to well past a deployment's worth of evidence.
beta_parameters = st.floats(min_value=0.05, max_value=500.0, allow_nan=False)

#: (alpha, beta) priors.
priors = st.tuples(beta_parameters, beta_parameters)

#: Forgetting factors strictly below 1.
forgetting_factors = st.floats(min_value=0.5, max_value=0.999)


@st.composite
def beta_states(draw: st.DrawFn, arms: Sequence[Arm | str] | None = None) -> Any:
    """Beta posteriors: ordinary, extreme and tie-prone ones.

    Without ``arms``, one :class:`~speechbandit.Beta`; with them, a dict of one
    per arm name. Extreme states have parameters at the smallest a
    forgetting policy keeps (:data:`~speechbandit.propensity.MIN_PARAMETER`,
    1e-3) or past a year of evidence (1e6);
    tie-prone ones repeat a single posterior across arms, or have alpha ==
    beta, so an implementation's tie-breaking is exercised.
    """
    extreme = st.sampled_from([1e-3, 2e-3, 1e3, 1e6])
    parameter = st.one_of(beta_parameters, extreme, st.integers(1, 40).map(float))
    single = st.builds(Beta, parameter, parameter)
    symmetric = parameter.map(lambda p: Beta(p, p))
    one = st.one_of(single, symmetric)
    if arms is None:
        return draw(one)
    names = [a if isinstance(a, str) else a.name for a in arms]
    if draw(st.booleans()):
        shared = draw(one)
        return dict.fromkeys(names, shared)
    return {name: draw(one) for name in names}


# -- rewards -------------------------------------------------------------------

#: Rewards a policy must accept: binary votes, observer shares, any number in [0, 1].
rewards = st.one_of(
    st.sampled_from([0.0, 1.0]),
    st.sampled_from([0.0, 1 / 3, 2 / 3, 1.0]),
    st.floats(min_value=0.0, max_value=1.0, allow_nan=False),
)

#: Values no policy may accept as a reward.
bad_rewards = st.one_of(
    st.just(float("nan")),
    st.just(float("inf")),
    st.just(float("-inf")),
    st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
    st.floats(max_value=0.0, exclude_max=True, allow_infinity=False),
    st.just("1"),
    st.just(None),
    st.just([1.0]),
    st.just(True),
)


def reward_streams(
    *,
    kind: Literal["binary", "fractional", "any"] = "any",
    no_reward: bool = True,
    min_size: int = 0,
    max_size: int = 60,
) -> st.SearchStrategy[list[float | NoReward]]:
    """Streams of rewards, one per interaction, with :data:`NO_REWARD` gaps.

    ``kind``: ``"binary"`` (0 or 1, a rating's verdict), ``"fractional"``
    (shares of three observers' votes), ``"any"`` (every number in [0, 1]).
    With ``no_reward`` about one interaction in six gave nothing to score.
    """
    values: st.SearchStrategy[float] = {
        "binary": st.sampled_from([0.0, 1.0]),
        "fractional": st.sampled_from([0.0, 1 / 3, 2 / 3, 1.0]),
        "any": rewards,
    }[kind]
    item: st.SearchStrategy[float | NoReward] = values
    if no_reward:
        item = st.one_of(values, values, values, values, values, st.just(NO_REWARD))
    return st.lists(item, min_size=min_size, max_size=max_size)


# -- contexts ------------------------------------------------------------------


class _Spec(Protocol):
    @property
    def variables(self) -> Any: ...


def _variable_values(variable: Any, name: str) -> st.SearchStrategy[object]:
    """What one variable may be: one of its levels, or a number for a continuous one."""
    levels = getattr(variable, "levels", variable)
    if hasattr(variable, "center") and hasattr(variable, "scale"):  # a Continuous variable
        center, scale = float(variable.center), float(variable.scale)
        return st.floats(center - 3 * scale, center + 3 * scale, allow_nan=False)
    if isinstance(levels, (str, bytes)) or not isinstance(levels, Collection) or not levels:
        raise InvalidArgumentError(f"context variable {name!r} has no levels: {levels!r}")
    return st.sampled_from(list(levels))


def contexts(spec: _Spec, *, partial: bool = True) -> st.SearchStrategy[dict[str, object]]:
    """Contexts for a :class:`speechbandit.context.ContextSpec`, or anything with ``.variables``.

    ``variables`` is either a mapping of variable name to its levels, or a sequence of
    variables with a ``name`` and either ``levels`` (categorical) or ``center`` and
    ``scale`` (continuous: numbers within three scales of the center are drawn). With
    ``partial`` some variables are absent, as an unknown variable is (the robot could not
    tell whether the visitor was alone, say).
    """
    declared = spec.variables
    if isinstance(declared, Mapping):
        pairs = [(str(name), value) for name, value in declared.items()]
    else:
        pairs = [(str(variable.name), variable) for variable in declared]
    values = {name: _variable_values(variable, name) for name, variable in pairs}

    @st.composite
    def draw_context(draw: st.DrawFn) -> dict[str, object]:
        context: dict[str, object] = {}
        for name, value in values.items():
            if partial and draw(st.integers(0, 4)) == 0:
                continue
            context[name] = draw(value)
        return context

    return draw_context()


# -- ledger interleavings ------------------------------------------------------


@attrs.frozen
class Decide:
    """``learner.decide(allowed=allowed)``."""

    allowed: tuple[str, ...] | None = None


@attrs.frozen
class RewardStep:
    """``learner.reward(id, value, signal=signal)`` for the ``decision``-th decision so far
    (taken modulo their number; skipped when there is none)."""

    decision: int
    value: float | NoReward
    signal: str | None = None


@attrs.frozen
class Timeout:
    """The clock moves on ``seconds`` (past a ``reward_timeout``, pending decisions expire)."""

    seconds: float


@attrs.frozen
class Restore:
    """The process stops and ``Learner.open(path)`` resumes from the store."""


#: One step of a robot's life with its ledger.
LedgerStep = Decide | RewardStep | Timeout | Restore


def ledger_steps(
    arms: Sequence[Arm | str],
    *,
    signals: Sequence[str] = ("R_u",),
    max_size: int = 30,
) -> st.SearchStrategy[list[LedgerStep]]:
    """Interleavings of decide, reward, timeout and restore for a ledger over ``arms``.

    Rewards name earlier decisions (sometimes the same one twice, or one that
    has expired: the ledger must refuse or accept them consistently) and any of
    ``signals``; timeouts move a test clock.
    """
    names = [a if isinstance(a, str) else a.name for a in arms]
    if not names:
        raise InvalidArgumentError("ledger_steps needs at least one arm")
    allowed = st.one_of(
        st.none(),
        st.lists(st.sampled_from(names), min_size=1, unique=True).map(tuple),
    )
    step = st.one_of(
        st.builds(Decide, allowed),
        st.builds(
            RewardStep,
            st.integers(0, 50),
            st.one_of(rewards, st.just(NO_REWARD)),
            st.sampled_from([None, *signals]),
        ),
        st.builds(Timeout, st.sampled_from([1.0, 60.0, 3600.0])),
        st.just(Restore()),
    )
    return st.lists(step, max_size=max_size)


# -- transcripts ---------------------------------------------------------------

_SAYINGS = [
    "Hello!",
    "Where is the bookshop?",
    "On the second floor, to the left.",
    "And the toilets?",
    "トイレはどこですか",
    "Next to the escalator.",
    "ok",
    "",
]


@st.composite
def transcripts(draw: st.DrawFn, *, closing: bool | None = None, max_turns: int = 8) -> list[Turn]:
    """Turn logs of an encounter, for R_c (closure) and R_t (turns).

    Speakers alternate or repeat at random, so consecutive turns by one
    speaker (one segment for R_t) occur. ``closing=True`` ends on a visitor's
    farewell or thanks from :data:`~speechbandit.rewards.CLOSING_PHRASES`,
    ``False`` never uses one, ``None`` either.
    """
    speakers = draw(st.lists(st.sampled_from(["robot", "user"]), max_size=max_turns))
    turns = [Turn(speaker, draw(st.sampled_from(_SAYINGS))) for speaker in speakers]  # type: ignore[arg-type]
    if closing is None:
        closing = draw(st.booleans())
    if closing:
        phrase = draw(st.sampled_from(CLOSING_PHRASES))
        turns.append(Turn("user", draw(st.sampled_from([phrase, phrase.capitalize() + "!"]))))
    return turns


__getattr__ = renamed_names(__name__, globals(), {"Reward": "RewardStep"})
