"""Simulated visitors: how likely each arm is to earn a reward, round by round.

An environment gives, for a round and (when it has them) the visitors'
contexts, every arm's success probability. :func:`~speechbandit.sim.simulate`
draws Bernoulli rewards from them and measures regret against the best arm
of each round.

Examples
--------
>>> from speechbandit.sim import BernoulliEnvironment, paper_environment
>>> env = BernoulliEnvironment({"SC": 0.4, "ND": 0.6})
>>> env.best_arm.name
'ND'
>>> paper = paper_environment("R_u", "uniform")
>>> round(paper.rates["FC"], 3), paper.best_arm.name
(0.737, 'FC')
"""

from __future__ import annotations

import itertools
from collections.abc import Hashable, Mapping
from typing import Any, Final, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt
from scipy import special

from ..arms import SPEECH_ARMS, Arm, NamedArm, check_arms
from ..checks import number
from ..errors import InvalidArgumentError
from ..paper import paper_counts, paper_effects

__all__ = [
    "DEFAULT_CONTEXT_MIX",
    "BernoulliEnvironment",
    "ContextualEnvironment",
    "DriftingEnvironment",
    "Environment",
    "paper_contextual_environment",
    "paper_environment",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
#: Per context feature, the level index of every replication and round, shape (R, T).
Contexts = dict[str, IntArray]

#: An assumed mix of visitors for :class:`ContextualEnvironment` (the paper
#: reports effects, not how often each context occurred): feature -> level -> share.
DEFAULT_CONTEXT_MIX: Final[Mapping[str, Mapping[Hashable, float]]] = {
    "crowd": {False: 0.6, True: 0.4},
    "group": {"group": 0.5, "single": 0.5},
    "ask_direction": {False: 0.85, True: 0.15},
    "motivation": {"function": 0.45, "experiment": 0.3, "curiosity": 0.15, "education": 0.1},
}


@runtime_checkable
class Environment(Protocol):
    """What the runner needs from an environment.

    ``probabilities`` returns the success probability of every arm, shape
    ``(K,)`` when it is the same for every replication, else ``(R, K)``.
    """

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in the order probabilities are given."""
        ...

    def draw_contexts(self, rng: np.random.Generator, replications: int, rounds: int) -> Contexts:
        """Level indices of every context feature, shape (replications, rounds); {} if none."""
        ...

    def probabilities(self, round_index: int, contexts: Mapping[str, IntArray]) -> FloatArray:
        """Success probabilities at ``round_index`` (0-based) for contexts of shape (R,)."""
        ...

    def context_at(self, contexts: Contexts, replication: int, round_index: int) -> dict[str, Any]:
        """The context of one decision as a policy sees it (feature -> level); {} if none."""
        ...

    def mean_rates(self, rounds: int) -> FloatArray:
        """Every arm's success probability averaged over ``rounds`` rounds and the contexts."""
        ...


def _as_arm(key: object) -> Arm:
    if isinstance(key, str):
        for arm in SPEECH_ARMS:
            if arm.name == key:
                return arm
        return NamedArm(key)
    if isinstance(getattr(key, "name", None), str):
        return key  # type: ignore[return-value]
    raise InvalidArgumentError(f"{key!r} is neither an arm nor an arm name")


_PROBABILITY: Final = number(low=0.0, high=1.0)
_REAL: Final = number()
_COUNT: Final = number(integer=True, low=0)


def _rate_map(rates: object, what: str) -> tuple[tuple[Arm, ...], FloatArray]:
    if not isinstance(rates, Mapping) or not rates:
        raise InvalidArgumentError(
            f"{what} must be a non-empty mapping of arm or arm name to a probability, got {rates!r}"
        )
    arms = check_arms([_as_arm(key) for key in rates])
    values = [
        _PROBABILITY(f"the rate of {arm.name}", v)
        for arm, v in zip(arms, rates.values(), strict=True)
    ]
    return arms, np.array(values, dtype=np.float64)


class BernoulliEnvironment:
    """Every visitor rewards arm ``a`` with the same probability ``rates[a]``.

    Parameters
    ----------
    rates : mapping of Arm or arm name to float
        Success probabilities in [0, 1]. Names of the paper's arms (``"SC"``)
        become its :data:`~speechbandit.SPEECH_ARMS`, other names
        :class:`~speechbandit.NamedArm` values.

    Examples
    --------
    >>> env = BernoulliEnvironment({"SC": 0.2, "FD": 0.7})
    >>> [arm.name for arm in env.arms], env.rates
    (['SC', 'FD'], {'SC': 0.2, 'FD': 0.7})
    """

    def __init__(self, rates: Mapping[Arm | str, float]) -> None:
        self._arms, self._p = _rate_map(rates, "rates")
        self._p.flags.writeable = False

    def __repr__(self) -> str:
        body = ", ".join(
            f"{a.name}={p:.3g}" for a, p in zip(self._arms, self._p.tolist(), strict=True)
        )
        return f"BernoulliEnvironment({body})"

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in the order of ``rates``."""
        return self._arms

    @property
    def rates(self) -> dict[str, float]:
        """Arm name -> success probability."""
        return {arm.name: p for arm, p in zip(self._arms, self._p.tolist(), strict=True)}

    @property
    def best_arm(self) -> Arm:
        """The arm of highest success probability (the first of equals)."""
        return self._arms[int(np.argmax(self._p))]

    def draw_contexts(self, rng: np.random.Generator, replications: int, rounds: int) -> Contexts:
        """No contexts: {}."""
        return {}

    def probabilities(self, round_index: int, contexts: Mapping[str, IntArray]) -> FloatArray:
        """The rates, shape (K,), the same array every round."""
        return self._p

    def context_at(self, contexts: Contexts, replication: int, round_index: int) -> dict[str, Any]:
        """No context: {}."""
        return {}

    def mean_rates(self, rounds: int) -> FloatArray:
        """The rates."""
        return self._p.copy()


class DriftingEnvironment:
    """Rates that move from ``before`` to ``after``: at once, or linearly over some rounds.

    Like the weekday/holiday shift of the field study. At round ``t``
    (0-based, cold-start pulls included) the rates are
    ``(1 - w) * before + w * after`` with ``w = 0`` before ``start``,
    ``w = (t - start + 1) / (duration + 1)`` during the drift and 1 after it;
    ``duration=0`` switches at ``start``.

    Parameters
    ----------
    before, after : mapping of Arm or arm name to float
        Rates before and after; the same arms in the same order.
    start : int
        The first round that differs from ``before``.
    duration : int
        Rounds the drift takes (0: an abrupt switch).

    Examples
    --------
    >>> env = DriftingEnvironment({"a": 0.8, "b": 0.2}, {"a": 0.2, "b": 0.8}, start=10)
    >>> env.rates_at(9), env.rates_at(10)
    ({'a': 0.8, 'b': 0.2}, {'a': 0.2, 'b': 0.8})
    >>> slow = DriftingEnvironment({"a": 0.8, "b": 0.2}, {"a": 0.2, "b": 0.8}, start=0, duration=1)
    >>> slow.rates_at(0)
    {'a': 0.5, 'b': 0.5}
    """

    def __init__(
        self,
        before: Mapping[Arm | str, float],
        after: Mapping[Arm | str, float],
        *,
        start: int,
        duration: int = 0,
    ) -> None:
        self._arms, self._before = _rate_map(before, "before")
        arms_after, self._after = _rate_map(after, "after")
        if [a.name for a in arms_after] != [a.name for a in self._arms]:
            raise InvalidArgumentError(
                "before and after must name the same arms in the same order, got "
                f"{[a.name for a in self._arms]} and {[a.name for a in arms_after]}"
            )
        self._start = int(_COUNT("start", start))
        self._duration = int(_COUNT("duration", duration))
        self._cache: dict[int, FloatArray] = {}

    def __repr__(self) -> str:
        return f"DriftingEnvironment(start={self._start}, duration={self._duration})"

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in the order of ``before``."""
        return self._arms

    @property
    def start(self) -> int:
        """The first round that differs from ``before``."""
        return self._start

    @property
    def duration(self) -> int:
        """Rounds the drift takes."""
        return self._duration

    def _weight(self, round_index: int) -> float:
        if round_index < self._start:
            return 0.0
        return min(1.0, (round_index - self._start + 1) / (self._duration + 1))

    def rates_at(self, round_index: int) -> dict[str, float]:
        """Arm name -> success probability at ``round_index``."""
        values = self.probabilities(int(_COUNT("round_index", round_index)), {}).tolist()
        return {arm.name: p for arm, p in zip(self._arms, values, strict=True)}

    def draw_contexts(self, rng: np.random.Generator, replications: int, rounds: int) -> Contexts:
        """No contexts: {}."""
        return {}

    def probabilities(self, round_index: int, contexts: Mapping[str, IntArray]) -> FloatArray:
        """The rates at ``round_index``, shape (K,)."""
        w = self._weight(round_index)
        if w == 0.0:
            return self._before
        if w == 1.0:
            return self._after
        cached = self._cache.get(round_index)
        if cached is None:
            cached = (1.0 - w) * self._before + w * self._after
            if len(self._cache) < 100_000:
                self._cache[round_index] = cached
        return cached

    def context_at(self, contexts: Contexts, replication: int, round_index: int) -> dict[str, Any]:
        """No context: {}."""
        return {}

    def mean_rates(self, rounds: int) -> FloatArray:
        """The rates averaged over rounds 0 .. rounds - 1."""
        weights = np.array([self._weight(t) for t in range(max(rounds, 1))])
        w = float(weights.mean())
        return np.asarray((1.0 - w) * self._before + w * self._after, dtype=np.float64)


def _parse_term(
    term: object, arms: tuple[Arm, ...], mix: dict[str, list[Hashable]]
) -> tuple[int | None, str, int]:
    if not isinstance(term, str) or not term:
        raise InvalidArgumentError(f"an effect term must be a string like 'ND:crowd', got {term!r}")
    arm_name, _, rest = term.rpartition(":")
    arm_index: int | None = None
    if arm_name:
        names = [a.name for a in arms]
        if arm_name not in names:
            raise InvalidArgumentError(
                f"effect {term!r} names arm {arm_name!r}; the arms are {', '.join(names)}"
            )
        arm_index = names.index(arm_name)
    feature, equals, level_text = rest.partition("=")
    if feature not in mix:
        raise InvalidArgumentError(
            f"effect {term!r} names feature {feature!r}; the features are {', '.join(mix)}"
        )
    levels = mix[feature]
    if not equals:
        yes = [i for i, level in enumerate(levels) if level is True]
        if not yes:
            raise InvalidArgumentError(
                f"effect {term!r}: {feature!r} is not a yes/no feature, write {feature}=<level>"
            )
        return arm_index, feature, yes[0]
    texts = [str(level) for level in levels]
    if level_text not in texts:
        raise InvalidArgumentError(
            f"effect {term!r}: {feature!r} has levels {', '.join(texts)}, not {level_text!r}"
        )
    return arm_index, feature, texts.index(level_text)


def _check_mix(mix: object) -> dict[str, tuple[list[Hashable], FloatArray]]:
    if not isinstance(mix, Mapping) or not mix:
        raise InvalidArgumentError(f"mix must map features to {{level: share}}, got {mix!r}")
    checked: dict[str, tuple[list[Hashable], FloatArray]] = {}
    for feature, levels in mix.items():
        if not isinstance(feature, str) or not feature or ":" in feature or "=" in feature:
            raise InvalidArgumentError(
                f"a feature must be a name without ':' or '=', got {feature!r}"
            )
        if not isinstance(levels, Mapping) or not levels:
            raise InvalidArgumentError(
                f"mix[{feature!r}] must map levels to shares, got {levels!r}"
            )
        names = list(levels)
        if len({str(level) for level in names}) != len(names):
            raise InvalidArgumentError(f"mix[{feature!r}] has levels that print alike: {names!r}")
        shares = np.array(
            [_PROBABILITY(f"the share of {feature}={level}", s) for level, s in levels.items()]
        )
        if abs(float(shares.sum()) - 1.0) > 1e-9:
            raise InvalidArgumentError(
                f"the shares of mix[{feature!r}] must sum to 1, got {float(shares.sum())!r}"
            )
        checked[feature] = (names, shares / shares.sum())
    return checked


class ContextualEnvironment:
    """Visitors with contexts; success follows a logistic model of arm x context.

    ``logit P(success | arm, context) = intercept[arm] + sum of the effects
    of the context's levels``, where an effect is either a main effect
    (``"crowd"``, ``"motivation=education"``) or an arm-specific one
    (``"ND:crowd"``); a bare feature name means its level ``True``. Levels
    without an effect add 0 (they are baselines). Each round every
    replication's visitor draws each feature independently from ``mix``.

    Policies get the context as a dict (``{"crowd": True, "group": "single",
    ...}``); the runner's regret is measured against the best arm for each
    visitor's context.

    Parameters
    ----------
    intercepts : mapping of Arm or arm name to float
        Log-odds of success of every arm at the baseline context.
    effects : mapping of str to float, optional
        Term -> log-odds effect.
    mix : mapping of feature -> (level -> share), optional
        How often each level occurs; :data:`DEFAULT_CONTEXT_MIX` by default.

    Examples
    --------
    >>> env = ContextualEnvironment(
    ...     {"SC": 0.0, "ND": 0.0},
    ...     {"ND:group=single": 2.0},
    ...     mix={"group": {"group": 0.5, "single": 0.5}},
    ... )
    >>> round(env.probability("ND", {"group": "single"}), 3)
    0.881
    >>> env.probability("SC", {"group": "single"})
    0.5
    >>> env.best_arm.name
    'ND'
    """

    def __init__(
        self,
        intercepts: Mapping[Arm | str, float],
        effects: Mapping[str, float] | None = None,
        *,
        mix: Mapping[str, Mapping[Hashable, float]] | None = None,
    ) -> None:
        if not isinstance(intercepts, Mapping) or not intercepts:
            raise InvalidArgumentError(
                f"intercepts must be a non-empty mapping of arm to log-odds, got {intercepts!r}"
            )
        self._arms = check_arms([_as_arm(key) for key in intercepts])
        self._intercepts = np.array(
            [
                _REAL(f"the intercept of {a.name}", v)
                for a, v in zip(self._arms, intercepts.values(), strict=True)
            ]
        )
        self._mix = _check_mix(DEFAULT_CONTEXT_MIX if mix is None else mix)
        levels = {feature: names for feature, (names, _) in self._mix.items()}
        k = len(self._arms)
        # Per feature, the log-odds added to each arm by each level: shape (levels, K).
        self._weights = {f: np.zeros((len(names), k)) for f, names in levels.items()}
        self._effects: dict[str, float] = {}
        if effects is not None:
            if not isinstance(effects, Mapping):
                raise InvalidArgumentError(f"effects must map terms to log-odds, got {effects!r}")
            for term, value in effects.items():
                arm_index, feature, level = _parse_term(term, self._arms, levels)
                effect = _REAL(f"the effect {term!r}", value)
                if arm_index is None:
                    self._weights[feature][level, :] += effect
                else:
                    self._weights[feature][level, arm_index] += effect
                self._effects[term] = effect

    def __repr__(self) -> str:
        return (
            f"ContextualEnvironment(arms=[{', '.join(a.name for a in self._arms)}], "
            f"features=[{', '.join(self._mix)}])"
        )

    @property
    def arms(self) -> tuple[Arm, ...]:
        """The arms, in the order of ``intercepts``."""
        return self._arms

    @property
    def intercepts(self) -> dict[str, float]:
        """Arm name -> log-odds at the baseline context."""
        return {a.name: v for a, v in zip(self._arms, self._intercepts.tolist(), strict=True)}

    @property
    def effects(self) -> dict[str, float]:
        """Term -> log-odds effect, as given."""
        return dict(self._effects)

    @property
    def mix(self) -> dict[str, dict[Hashable, float]]:
        """Feature -> level -> share."""
        return {f: dict(zip(names, p.tolist(), strict=True)) for f, (names, p) in self._mix.items()}

    @property
    def rates(self) -> dict[str, float]:
        """Arm name -> success probability averaged over the context mix."""
        return {a.name: p for a, p in zip(self._arms, self.mean_rates(1).tolist(), strict=True)}

    @property
    def best_arm(self) -> Arm:
        """The arm of highest success probability averaged over the mix."""
        return self._arms[int(np.argmax(self.mean_rates(1)))]

    def probability(self, arm: Arm | str, context: Mapping[str, Any]) -> float:
        """P(success) of ``arm`` for a visitor with ``context`` (every feature given)."""
        names = [a.name for a in self._arms]
        name = arm if isinstance(arm, str) else getattr(arm, "name", None)
        if name not in names:
            raise InvalidArgumentError(f"{arm!r} is not an arm; the arms are {', '.join(names)}")
        if not isinstance(context, Mapping) or set(context) != set(self._mix):
            raise InvalidArgumentError(
                f"context must give exactly the features {', '.join(self._mix)}, got {context!r}"
            )
        logit = float(self._intercepts[names.index(name)])
        for feature, (levels, _) in self._mix.items():
            value = context[feature]
            matches = [
                i for i, level in enumerate(levels) if level == value and type(level) is type(value)
            ]
            if not matches:
                raise InvalidArgumentError(
                    f"{feature}={value!r} is not a level; the levels are {levels!r}"
                )
            logit += float(self._weights[feature][matches[0], names.index(name)])
        return float(special.expit(logit))

    def _combinations(self) -> tuple[FloatArray, FloatArray]:
        """Every context combination: its probability and its log-odds per arm."""
        features = list(self._mix)
        shares, logits = [], []
        for combo in itertools.product(*(range(len(self._mix[f][0])) for f in features)):
            share = 1.0
            logit = self._intercepts.copy()
            for feature, level in zip(features, combo, strict=True):
                share *= float(self._mix[feature][1][level])
                logit += self._weights[feature][level]
            shares.append(share)
            logits.append(logit)
        return np.array(shares), np.array(logits)

    def draw_contexts(self, rng: np.random.Generator, replications: int, rounds: int) -> Contexts:
        """Each feature's level index for every replication and round, drawn from the mix."""
        return {
            feature: rng.choice(len(names), size=(replications, rounds), p=shares).astype(np.intp)
            for feature, (names, shares) in self._mix.items()
        }

    def probabilities(self, round_index: int, contexts: Mapping[str, IntArray]) -> FloatArray:
        """Shape (R, K): the success probability of every arm for each visitor."""
        logit: FloatArray | None = None
        for feature, weights in self._weights.items():
            part = weights[contexts[feature]]
            logit = part if logit is None else logit + part
        assert logit is not None
        return np.asarray(special.expit(logit + self._intercepts), dtype=np.float64)

    def context_at(self, contexts: Contexts, replication: int, round_index: int) -> dict[str, Any]:
        """The context of one visitor: feature -> level."""
        return {
            feature: self._mix[feature][0][int(levels[replication, round_index])]
            for feature, levels in contexts.items()
        }

    def mean_rates(self, rounds: int) -> FloatArray:
        """Every arm's success probability averaged over the mix (exact, not sampled)."""
        shares, logits = self._combinations()
        return np.asarray(shares @ special.expit(logits), dtype=np.float64)


def _check_source(reward: str, source: str) -> None:
    if reward not in ("R_u", "R_c", "R_t"):
        raise InvalidArgumentError(f"reward must be one of R_u, R_c, R_t, got {reward!r}")
    if source not in ("uniform", "thompson"):
        raise InvalidArgumentError(f"source must be 'uniform' or 'thompson', got {source!r}")


def paper_environment(reward: str = "R_u", source: str = "uniform") -> BernoulliEnvironment:
    """The field study as a Bernoulli environment: each arm's observed success rate.

    Parameters
    ----------
    reward : {"R_u", "R_c", "R_t"}
        User rating >= 6, conversation closure, or >= 2 turns.
    source : {"uniform", "thompson"}
        ``"uniform"``: the uniform-sampling run (Appendix Table A1; about 75
        visitors per arm, unbiased rates, mostly holidays). ``"thompson"``:
        the whole Thompson-sampling run (Table 2; mostly weekdays; rates of
        rarely chosen arms rest on few visitors).

    Examples
    --------
    >>> env = paper_environment("R_t", "thompson")
    >>> env.rates["SC"] == 118 / 198
    True
    """
    _check_source(reward, source)
    counts = paper_counts(reward, source)
    by_name = {arm.name: arm for arm in SPEECH_ARMS}
    return BernoulliEnvironment({by_name[name]: wins / n for name, (n, wins) in counts.items()})


_PAPER_TERMS: Final = {
    "crowd_T": "crowd",
    "grp_single_T": "group=single",
    "ask_directions_T": "ask_direction",
    "motivation_experiment": "motivation=experiment",
    "motivation_curiosity": "motivation=curiosity",
    "motivation_education": "motivation=education",
}


def paper_contextual_environment(
    reward: str = "R_u",
    source: str = "uniform",
    *,
    mix: Mapping[str, Mapping[Hashable, float]] | None = None,
) -> ContextualEnvironment:
    """The field study with context: the paper's significant GLM effects on its rates.

    The effects are the GLM terms with p < .05 (the others, mostly from
    quasi-separated cells with huge standard errors, are left at 0); each
    arm's intercept is then set so that its success rate averaged over
    ``mix`` equals the rate of :func:`paper_environment` with the same
    ``reward`` and ``source``.

    Examples
    --------
    >>> env = paper_contextual_environment("R_u")
    >>> env.effects["ND:group=single"]
    1.95
    >>> round(env.rates["FC"], 3) == round(paper_environment("R_u").rates["FC"], 3)
    True
    """
    from scipy import optimize  # only needed here; keeps the CLI's start-up short

    _check_source(reward, source)
    targets = paper_environment(reward, source).rates
    effects: dict[str, float] = {}
    for term, (beta, _) in paper_effects(reward).items():
        arm, _, name = term.rpartition(":")
        effects[f"{arm}:{_PAPER_TERMS[name]}" if arm else _PAPER_TERMS[name]] = beta
    base = ContextualEnvironment(dict.fromkeys(targets, 0.0), effects, mix=mix)
    shares, logits = base._combinations()
    intercepts: dict[str, float] = {}
    for k, (name, target) in enumerate(targets.items()):
        target = min(max(target, 1e-9), 1.0 - 1e-9)

        def gap(shift: float, column: int = k, goal: float = target) -> float:
            return float(shares @ special.expit(logits[:, column] + shift)) - goal

        intercepts[name] = float(optimize.brentq(gap, -40.0, 40.0, xtol=1e-12))
    by_name = {arm.name: arm for arm in SPEECH_ARMS}
    return ContextualEnvironment(
        {by_name[name]: value for name, value in intercepts.items()}, effects, mix=mix
    )
