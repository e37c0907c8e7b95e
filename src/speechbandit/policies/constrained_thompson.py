"""Thompson sampling for one signal while others stay above their floors (issue 15).

The field study learnt one reward at a time; a deployment often wants one goal (the
visitors' ratings, ``R_u``) without giving up another (closing the talk, ``R_c``, at
least 30 % of the time). :class:`ConstrainedThompson` keeps a Beta posterior per arm for
the objective and for every constrained signal. Each choice draws all of them: the arms
whose *sampled* constraint values all clear their floors are feasible, and the feasible
arm with the largest sampled objective is played. When no arm is feasible in a draw, the
most feasible is played: the one whose worst sampled margin, ``min_c (theta_c - floor_c)``,
is largest. Sampling the constraints (rather than using their means) keeps exploring an
arm whose constraint is uncertain, as Thompson sampling does for the objective.

Propensities are exact (one-dimensional numerical integration, error below ~1e-6) or,
with ``propensity_draws=N``, a seeded Monte Carlo estimate from ``N`` joint draws (a
separate generator seeded by the posterior, so asking does not move :meth:`select`'s
random stream).

Several signals at once
-----------------------
:meth:`update` learns the objective from ``reward`` and each constraint from
``rewards={signal: value}``. The :class:`~speechbandit.Learner` passes that mapping to a
policy whose ``signals`` attribute names them (this one): when the learning signal
(``learn_from``, which must be the objective) arrives, the decision's constraint values
stored *before* it are learnt with it. Record the constraint signals first (the robot's
transcript-computed ``R_c`` comes before the tablet's rating), or they are not learnt.

Examples
--------
>>> from speechbandit import SPEECH_ARMS, ConstrainedThompson
>>> policy = ConstrainedThompson(SPEECH_ARMS, objective="R_u", constraints={"R_c": 0.3},
...                              seed=1)
>>> policy.update("ND", 1.0, rewards={"R_c": 0.0})
>>> policy.belief("R_c", "ND")
Beta(alpha=1.0, beta=2.0)
>>> round(sum(policy.propensities().values()), 9)
1.0
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from datetime import datetime
from typing import Any, ClassVar, Never

import numpy as np
import numpy.typing as npt
from scipy import integrate, special

from ..arms import Arm
from ..beta import Beta
from ..checks import check_text, number
from ..errors import InvalidArgumentError, StateFormatError
from ..protocols import Context
from ._base import (
    ArmSet,
    Seed,
    check_context,
    check_reward,
    check_timestamp,
    dump_arms,
    envelope,
    load_arms,
    make_rng,
    open_envelope,
    refuse_positional,
    rng_from_dict,
    rng_to_dict,
    stored_floats,
)

__all__ = ["ConstrainedThompson"]

_FLOOR = number(low=0.0, high=1.0)
_DRAWS = number(integer=True, low=100, high=10_000_000)
_PRIOR = number(low=1e-3, high=1e9)
#: Points of the grid on which the all-infeasible case is integrated.
_GRID = 4001


class ConstrainedThompson(ArmSet):
    """Maximise ``objective`` by Thompson sampling among arms whose sampled constraints hold.

    Parameters
    ----------
    arms : iterable of Arm
        The arms.
    objective : str
        The signal to maximise (the learner's ``learn_from``).
    constraints : Mapping[str, float]
        Each constrained signal and its floor in [0, 1] (``{"R_c": 0.3}``).
    prior : tuple of float
        The Beta prior ``(alpha, beta)`` of every arm and signal, ``(1, 1)`` by default.
    propensity_draws : int, optional
        Monte Carlo propensities from this many joint draws; exact by default.
    seed : int, SeedSequence, Generator or None
        The random stream of :meth:`select` (keyword-only).
    """

    kind: ClassVar[str] = "constrained-thompson"

    def __init__(
        self,
        arms: Iterable[Arm],
        *positional: Never,
        objective: str = "R_u",
        constraints: Mapping[str, float] | None = None,
        prior: tuple[float, float] = (1.0, 1.0),
        propensity_draws: int | None = None,
        seed: Seed = None,
    ) -> None:
        refuse_positional("ConstrainedThompson", positional)
        self._set_arms(arms)
        self._objective = check_text("objective", objective)
        if constraints is None or not isinstance(constraints, Mapping) or not constraints:
            raise InvalidArgumentError(
                "constraints must map one or more signals to their floors, like "
                f"{{'R_c': 0.3}}; got {constraints!r}"
            )
        floors: dict[str, float] = {}
        for signal, floor in constraints.items():
            check_text("constraints", signal)
            if signal == self._objective:
                raise InvalidArgumentError(
                    f"{signal!r} is the objective; a constraint must be another signal"
                )
            floors[signal] = float(_FLOOR(f"constraints[{signal!r}]", floor))
        self._floors = floors
        if not isinstance(prior, (tuple, list)) or len(prior) != 2:
            raise InvalidArgumentError(f"prior must be (alpha, beta), got {prior!r}")
        alpha0, beta0 = _PRIOR("prior alpha", prior[0]), _PRIOR("prior beta", prior[1])
        self._prior = (float(alpha0), float(beta0))
        self._draws: int | None = None
        if propensity_draws is not None:
            self._draws = int(_DRAWS("propensity_draws", propensity_draws))
        k = len(self._arms)
        self._alpha = {s: [self._prior[0]] * k for s in self.signals}
        self._beta = {s: [self._prior[1]] * k for s in self.signals}
        self._rng = make_rng(seed)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        from ..arms import SPEECH_ARMS

        yield {"arms": SPEECH_ARMS, "constraints": {"R_c": 0.3}, "seed": 1}
        yield {
            "arms": SPEECH_ARMS[:3],
            "objective": "liked",
            "constraints": {"R_c": 0.5, "R_t": 0.2},
            "propensity_draws": 20_000,
            "seed": 2,
        }

    def __repr__(self) -> str:
        floors = ", ".join(f"{s!r}: {f:g}" for s, f in self._floors.items())
        return (
            f"ConstrainedThompson(arms=[{', '.join(a.name for a in self._arms)}], "
            f"objective={self._objective!r}, constraints={{{floors}}})"
        )

    # -- what it learns ---------------------------------------------------------
    @property
    def objective(self) -> str:
        """The signal maximised."""
        return self._objective

    @property
    def constraints(self) -> dict[str, float]:
        """Each constrained signal's floor."""
        return dict(self._floors)

    @property
    def signals(self) -> tuple[str, ...]:
        """Every signal it learns from: the objective, then the constraints.

        The :class:`~speechbandit.Learner` passes a policy with this attribute the
        decision's stored rewards (``update(..., rewards=...)``).
        """
        return (self._objective, *self._floors)

    def belief(self, signal: str, arm: Arm | str) -> Beta:
        """The posterior of ``arm``'s mean under ``signal``."""
        if signal not in self._alpha:
            raise InvalidArgumentError(
                f"{signal!r} is not a signal of this policy; they are {', '.join(self.signals)}"
            )
        i = self._index(arm)
        return Beta(self._alpha[signal][i], self._beta[signal][i])

    def beliefs(self) -> dict[str, dict[str, Beta]]:
        """Every signal's posteriors, keyed by signal then arm name."""
        return {
            s: {a.name: Beta(self._alpha[s][i], self._beta[s][i]) for i, a in enumerate(self._arms)}
            for s in self.signals
        }

    # -- choosing ---------------------------------------------------------------
    def _choose(self, theta: Mapping[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.intp]:
        """The chosen position per row of joint draws ``theta[signal]`` (rows x arms)."""
        margin = np.min(
            np.stack([theta[s] - f for s, f in self._floors.items()]), axis=0
        )  # rows x arms
        feasible = margin >= 0
        objective = np.where(feasible, theta[self._objective], -np.inf)
        some = feasible.any(axis=1)
        chosen: npt.NDArray[np.intp] = np.where(
            some, np.argmax(objective, axis=1), np.argmax(margin, axis=1)
        )
        return chosen

    def _draw(
        self, rng: np.random.Generator, positions: list[int], size: int
    ) -> dict[str, npt.NDArray[np.float64]]:
        return {
            s: rng.beta(
                np.array([self._alpha[s][i] for i in positions]),
                np.array([self._beta[s][i] for i in positions]),
                size=(size, len(positions)),
            )
            for s in self.signals
        }

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """One joint draw: the feasible arm with the best sampled objective (else the most
        feasible)."""
        check_context(context)
        positions = list(self._positions(allowed))
        chosen = int(self._choose(self._draw(self._rng, positions, 1))[0])
        return self._arms[positions[chosen]]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The probability that :meth:`select` plays each arm (0 for arms not allowed)."""
        check_context(context)
        positions = list(self._positions(allowed))
        shares = self._monte_carlo(positions) if self._draws else self._exact(positions)
        result = dict.fromkeys((a.name for a in self._arms), 0.0)
        for i, share in zip(positions, shares, strict=True):
            result[self._arms[i].name] = float(share)
        return result

    def _monte_carlo(self, positions: list[int]) -> npt.NDArray[np.float64]:
        state: list[list[float]] = [[float(i) for i in positions]]
        state += [self._alpha[s] for s in self.signals] + [self._beta[s] for s in self.signals]
        entropy = [int(v * 1000) % 2**32 for row in state for v in row]
        rng = np.random.default_rng(entropy)
        assert self._draws is not None
        chosen = self._choose(self._draw(rng, positions, self._draws))
        counts = np.bincount(chosen, minlength=len(positions)).astype(np.float64)
        shares: npt.NDArray[np.float64] = counts / counts.sum()
        return shares

    def _exact(self, positions: list[int]) -> npt.NDArray[np.float64]:
        if len(positions) == 1:
            return np.ones(1)
        obj_a = np.array([self._alpha[self._objective][i] for i in positions])
        obj_b = np.array([self._beta[self._objective][i] for i in positions])
        # P(arm feasible): its constraint draws are independent of each other.
        feasible = np.ones(len(positions))
        for s, floor in self._floors.items():
            a = np.array([self._alpha[s][i] for i in positions])
            b = np.array([self._beta[s][i] for i in positions])
            feasible *= special.betaincc(a, b, floor)
        shares = np.zeros(len(positions))
        for k in range(len(positions)):
            others = [j for j in range(len(positions)) if j != k]

            def integrand(x: float, k: int = k, others: list[int] = others) -> float:
                density = math.exp(
                    (obj_a[k] - 1) * math.log(x)
                    + (obj_b[k] - 1) * math.log1p(-x)
                    - special.betaln(obj_a[k], obj_b[k])
                )
                below = special.betainc(obj_a[others], obj_b[others], x)
                return density * float(np.prod(1.0 - feasible[others] * (1.0 - below)))

            mean = obj_a[k] / (obj_a[k] + obj_b[k])
            value, _ = integrate.quad(integrand, 0.0, 1.0, points=[mean], limit=200, epsabs=1e-10)
            shares[k] = feasible[k] * value
        shares += self._infeasible(positions)
        normalised: npt.NDArray[np.float64] = shares / shares.sum()
        return normalised

    def _infeasible(self, positions: list[int]) -> npt.NDArray[np.float64]:
        """P(no arm feasible and arm k has the largest worst margin), on a grid of margins."""
        y = np.linspace(-1.0, 0.0, _GRID)
        below = []  # P(margin_k <= y) per arm, on the grid
        for i in positions:
            above = np.ones_like(y)
            for s, floor in self._floors.items():
                above *= special.betaincc(
                    self._alpha[s][i], self._beta[s][i], np.clip(y + floor, 0.0, 1.0)
                )
            below.append(1.0 - above)
        cdf = np.array(below)  # arms x grid; cdf[:, -1] = P(margin < 0) = P(infeasible)
        shares = np.zeros(len(positions))
        for k in range(len(positions)):
            rest = np.prod(np.delete(cdf, k, axis=0), axis=0)
            mid = 0.5 * (rest[1:] + rest[:-1])
            shares[k] = float(np.sum(np.diff(cdf[k]) * mid) + cdf[k][0] * rest[0])
        return shares

    # -- learning ---------------------------------------------------------------
    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
        rewards: Mapping[str, float] | None = None,
    ) -> None:
        """Learn the objective from ``reward`` and each constraint given in ``rewards``.

        ``rewards`` maps signals to values in [0, 1]; the constraint signals in it are
        learnt (the objective's, if there, is ``reward`` already; others are ignored).
        Everything is checked before anything changes.
        """
        i = self._index(arm)
        r = check_reward(reward)
        check_context(context)
        check_timestamp(timestamp)
        learnt = {self._objective: r}
        if rewards is not None:
            if not isinstance(rewards, Mapping):
                raise InvalidArgumentError(f"rewards must be a mapping, got {rewards!r:.80}")
            for signal in self._floors:
                if signal in rewards:
                    learnt[signal] = check_reward(rewards[signal])
        for signal, value in learnt.items():
            self._alpha[signal][i] += value
            self._beta[signal][i] += 1.0 - value

    # -- arms -------------------------------------------------------------------
    def _grow(self, arm: Arm) -> None:
        for s in self.signals:
            self._alpha[s].append(self._prior[0])
            self._beta[s].append(self._prior[1])

    def _shrink(self, position: int) -> None:
        for s in self.signals:
            del self._alpha[s][position]
            del self._beta[s][position]

    # -- stored form ------------------------------------------------------------
    def config(self) -> dict[str, Any]:
        """What defines this policy (JSON-ready)."""
        return {
            "arms": dump_arms(self._arms),
            "objective": self._objective,
            "constraints": dict(self._floors),
            "prior": list(self._prior),
            "propensity_draws": self._draws,
        }

    def to_dict(self) -> dict[str, Any]:
        """The whole policy as a JSON-ready dict, RNG state included."""
        state = {
            "alpha": {s: list(v) for s, v in self._alpha.items()},
            "beta": {s: list(v) for s, v in self._beta.items()},
            "rng": rng_to_dict(self._rng),
        }
        return envelope(self.kind, self.config(), state)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ConstrainedThompson:
        """Rebuild a policy from :meth:`to_dict`."""
        config, state = open_envelope(data, cls.kind)
        try:
            policy = cls(
                load_arms(config.get("arms")),
                objective=config.get("objective"),  # type: ignore[arg-type]
                constraints=config.get("constraints"),
                prior=tuple(config.get("prior") or ()),
                propensity_draws=config.get("propensity_draws"),
            )
        except InvalidArgumentError as exc:
            raise StateFormatError(f"stored constrained-thompson config: {exc}") from exc
        k = len(policy._arms)
        for key, target in (("alpha", policy._alpha), ("beta", policy._beta)):
            stored = state.get(key)
            if not isinstance(stored, Mapping) or set(stored) != set(policy.signals):
                raise StateFormatError(
                    f"stored {key!r} must map {', '.join(policy.signals)} to numbers per arm"
                )
            for s in policy.signals:
                target[s] = stored_floats(stored, s, k, low=1e-3, high=1e12)
        policy._rng = rng_from_dict(state.get("rng"))
        return policy
