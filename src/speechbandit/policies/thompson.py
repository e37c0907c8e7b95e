"""Beta-Bernoulli Thompson sampling, as in the field study, with forgetting."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping
from datetime import datetime
from typing import Any, Final, Literal

import numpy as np

from ..arms import Arm
from ..beta import Beta
from ..errors import InvalidArgumentError, StateFormatError
from ..propensity import thompson_propensities
from ..protocols import Context
from ._base import (
    ArmSet,
    Seed,
    check_context,
    check_probability,
    check_reward,
    check_timestamp,
    dump_arms,
    envelope,
    load_arms,
    make_rng,
    open_envelope,
    rng_from_dict,
    rng_to_dict,
    stored_floats,
)

__all__ = ["ThompsonSampling"]

Prior = tuple[float, float] | Beta
Discount = Literal["played", "all"]

# Draws for arms whose posterior has not changed are made in blocks, up to this
# many at a time: every draw is still used once, from the current posterior.
_MAX_BLOCK: Final = 64
# Keeps a parameter that forgetting shrinks geometrically from underflowing to 0.
_TINY: Final = float(np.finfo(np.float64).tiny)


def _pair(prior: object, what: str) -> tuple[float, float]:
    if isinstance(prior, Beta):
        return prior.alpha, prior.beta
    if (
        isinstance(prior, (tuple, list))
        and len(prior) == 2
        and all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in prior)
    ):
        alpha, beta = float(prior[0]), float(prior[1])
        if math.isfinite(alpha) and math.isfinite(beta) and alpha > 0 and beta > 0:
            return alpha, beta
    raise InvalidArgumentError(
        f"{what} must be a pair (alpha, beta) of finite numbers > 0 or a Beta, got {prior!r}"
    )


class ThompsonSampling(ArmSet):
    """Thompson sampling over Beta-Bernoulli arms.

    Each arm's success rate has a Beta(alpha, beta) posterior. :meth:`select`
    draws one value from every posterior and plays the largest; :meth:`update`
    applies the field study's rule to the played arm,
    ``alpha <- lambda * alpha + r`` and ``beta <- lambda * beta + (1 - r)``,
    with ``lambda`` the forgetting factor (1 is plain, conjugate Thompson
    sampling).

    Rewards may be fractional: 2/3 when two of three observers voted
    success adds 2/3 to alpha and 1/3 to beta, the expected update of a
    Bernoulli reward drawn with that probability.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    prior : (alpha, beta), Beta, or mapping of arm or arm name to either
        The prior of every arm, or of each arm (a mapping must name every arm).
    forgetting : float
        lambda in (0, 1]: how much of the old evidence an update keeps.
    seed : int, SeedSequence, Generator or None
        Where the randomness comes from.
    discount : {"played", "all"}
        ``"played"`` (the paper): only the played arm forgets. ``"all"``
        (discounted Thompson sampling, Raj and Kalyani 2017): every update
        shrinks every arm's evidence toward its prior,
        ``alpha <- alpha0 + lambda * (alpha - alpha0)``, before the played arm
        adds its reward.
    half_life : float or None
        Forgetting by wall-clock time: at each update, every arm's evidence
        shrinks toward its prior by ``0.5 ** (elapsed / half_life)``, with
        ``elapsed`` the seconds since the previous update. A robot idle all
        night forgets the night once, however few visitors came. Combines
        with ``forgetting``. Pass ``timestamp=`` to :meth:`update` to replay a log.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, ThompsonSampling
    >>> policy = ThompsonSampling(SPEECH_ARMS, seed=7)
    >>> arm = policy.select()
    >>> policy.update(arm, 1.0)
    >>> policy.posterior(arm)
    Beta(alpha=2.0, beta=1.0)
    >>> round(sum(policy.propensities().values()), 6)
    1.0
    """

    name: Final = "ThompsonSampling"

    def __init__(
        self,
        arms: Iterable[Arm],
        prior: Prior | Mapping[Arm | str, Prior] = (1.0, 1.0),
        forgetting: float = 1.0,
        seed: Seed = None,
        *,
        discount: Discount = "played",
        half_life: float | None = None,
    ) -> None:
        self._set_arms(arms)
        if isinstance(prior, Mapping):
            pairs: dict[int, tuple[float, float]] = {}
            for key, value in prior.items():
                pairs[self._index(key)] = _pair(value, f"the prior of {key!r}")
            missing = [a.name for i, a in enumerate(self._arms) if i not in pairs]
            if missing:
                raise InvalidArgumentError(f"the prior mapping lacks arms {', '.join(missing)}")
            self._default_prior = (1.0, 1.0)
            priors = [pairs[i] for i in range(len(self._arms))]
        else:
            self._default_prior = _pair(prior, "prior")
            priors = [self._default_prior] * len(self._arms)
        self._forgetting = check_probability("forgetting", forgetting)
        if discount not in ("played", "all"):
            raise InvalidArgumentError(f"discount must be 'played' or 'all', got {discount!r}")
        if discount == "all" and self._forgetting == 1.0 and half_life is None:
            raise InvalidArgumentError(
                "discount='all' needs forgetting < 1 (or a half_life): with neither it does nothing"
            )
        self._discount: Discount = discount
        if half_life is not None:
            if (
                isinstance(half_life, bool)
                or not isinstance(half_life, numbers.Real)
                or not math.isfinite(half_life)
                or half_life <= 0
            ):
                raise InvalidArgumentError(
                    f"half_life must be a positive number of seconds or None, got {half_life!r}"
                )
            half_life = float(half_life)
        self._half_life = half_life
        self._last_update: float | None = None
        self._alpha0 = [a for a, _ in priors]
        self._beta0 = [b for _, b in priors]
        self._alpha = list(self._alpha0)
        self._beta = list(self._beta0)
        self._rng = make_rng(seed)
        self._blocks: list[list[float]] = [[] for _ in self._arms]
        self._block_size = [1] * len(self._arms)

    def __repr__(self) -> str:
        names = ", ".join(arm.name for arm in self._arms)
        options = f"forgetting={self._forgetting}"
        if self._discount != "played":
            options += f", discount={self._discount!r}"
        if self._half_life is not None:
            options += f", half_life={self._half_life}"
        return f"ThompsonSampling(arms=[{names}], {options})"

    # -- choosing -----------------------------------------------------------

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Draw from every (allowed) arm's posterior and return the arm of the largest draw."""
        if context is not None:
            check_context(context)
        positions = self._positions(allowed)
        blocks, sizes, alpha, beta = self._blocks, self._block_size, self._alpha, self._beta
        best, choice = -1.0, 0
        for i in positions:
            block = blocks[i]
            if block:
                draw = block.pop()
            else:
                size = sizes[i]
                if size == 1:
                    draw = self._rng.beta(alpha[i], beta[i])
                else:
                    block = self._rng.beta(alpha[i], beta[i], size).tolist()
                    draw = block.pop()
                    blocks[i] = block
                sizes[i] = min(2 * size, _MAX_BLOCK)
            if draw > best:
                best, choice = draw, i
        return self._arms[choice]

    def propensities(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[str, float]:
        """The exact probability that :meth:`select` returns each arm, by arm name.

        One-dimensional quadrature of P(arm a has the largest draw); arms
        outside ``allowed`` get 0. The values sum to 1.
        """
        check_context(context)
        positions = self._positions(allowed)
        shares = thompson_propensities(
            [self._alpha[i] for i in positions], [self._beta[i] for i in positions]
        )
        result = dict.fromkeys((arm.name for arm in self._arms), 0.0)
        for i, share in zip(positions, shares.tolist(), strict=True):
            result[self._arms[i].name] = share
        return result

    # -- learning -----------------------------------------------------------

    def update(
        self,
        arm: Arm | str,
        reward: float,
        *,
        context: Context | None = None,
        timestamp: float | datetime | None = None,
    ) -> None:
        """Learn from one reward in [0, 1] earned by ``arm``.

        ``timestamp`` (seconds since the epoch, or an aware datetime) is when
        the reward was earned; it matters only with ``half_life`` and
        defaults to now.
        """
        i = self._index(arm)
        r = check_reward(reward)
        check_context(context)
        if timestamp is not None:
            check_timestamp(timestamp)
        lam = self._forgetting
        discount_all = self._discount == "all"
        if self._half_life is None and not discount_all:
            if lam == 1.0:
                self._alpha[i] += r
                self._beta[i] += 1.0 - r
            else:
                self._alpha[i] = max(lam * self._alpha[i] + r, _TINY)
                self._beta[i] = max(lam * self._beta[i] + (1.0 - r), _TINY)
            self._blocks[i] = []
            self._block_size[i] = 1
            return
        keep = [1.0] * len(self._arms)
        if self._half_life is not None:
            now = check_timestamp(timestamp)
            if self._last_update is not None and now > self._last_update:
                keep = [0.5 ** ((now - self._last_update) / self._half_life)] * len(keep)
            self._last_update = now if self._last_update is None else max(now, self._last_update)
        if discount_all:
            keep = [k * lam for k in keep]
        alpha0, beta0 = self._alpha0, self._beta0
        alpha = [a0 + k * (a - a0) for a, a0, k in zip(self._alpha, alpha0, keep, strict=True)]
        beta = [b0 + k * (b - b0) for b, b0, k in zip(self._beta, beta0, keep, strict=True)]
        if discount_all:
            alpha[i] += r
            beta[i] += 1.0 - r
        else:
            alpha[i] = max(lam * alpha[i] + r, _TINY)
            beta[i] = max(lam * beta[i] + (1.0 - r), _TINY)
        for j in range(len(alpha)):
            if alpha[j] != self._alpha[j] or beta[j] != self._beta[j]:
                self._blocks[j] = []
                self._block_size[j] = 1
        self._alpha, self._beta = alpha, beta

    # -- reading ------------------------------------------------------------

    def posterior(self, arm: Arm | str) -> Beta:
        """The current Beta posterior of ``arm``."""
        i = self._index(arm)
        return Beta(self._alpha[i], self._beta[i])

    def posteriors(self) -> dict[str, Beta]:
        """Every arm's posterior, by arm name."""
        return {
            arm.name: Beta(a, b)
            for arm, a, b in zip(self._arms, self._alpha, self._beta, strict=True)
        }

    def prior(self, arm: Arm | str) -> Beta:
        """The prior ``arm`` started from (and forgetting pulls toward)."""
        i = self._index(arm)
        return Beta(self._alpha0[i], self._beta0[i])

    @property
    def forgetting(self) -> float:
        """The forgetting factor lambda."""
        return self._forgetting

    # -- arms ---------------------------------------------------------------

    def add_arm(self, arm: Arm, prior: Prior | None = None) -> None:
        """Add an arm, starting at ``prior`` (by default the policy's prior)."""
        alpha0, beta0 = self._default_prior if prior is None else _pair(prior, "prior")
        checked = self._new_arm(arm)
        self._alpha0.append(alpha0)
        self._beta0.append(beta0)
        self._alpha.append(alpha0)
        self._beta.append(beta0)
        self._blocks.append([])
        self._block_size.append(1)
        self._attach(checked)

    def _shrink(self, position: int) -> None:
        for values in (
            self._alpha0,
            self._beta0,
            self._alpha,
            self._beta,
            self._blocks,
            self._block_size,
        ):
            del values[position]

    # -- stored form --------------------------------------------------------

    def config(self) -> dict[str, Any]:
        """What defines this policy, apart from what it has learnt (JSON-ready)."""
        return {
            "arms": dump_arms(self._arms),
            "prior": [[a, b] for a, b in zip(self._alpha0, self._beta0, strict=True)],
            "default_prior": list(self._default_prior),
            "forgetting": self._forgetting,
            "discount": self._discount,
            "half_life": self._half_life,
        }

    def to_dict(self) -> dict[str, Any]:
        """The whole policy as a JSON-ready dict, RNG state included."""
        return envelope(
            self.name,
            self.config(),
            {
                "alpha": list(self._alpha),
                "beta": list(self._beta),
                "last_update": self._last_update,
                "rng": rng_to_dict(self._rng),
                "blocks": [list(block) for block in self._blocks],
                "block_size": list(self._block_size),
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ThompsonSampling:
        """Rebuild a policy from :meth:`to_dict`; it continues exactly where it was."""
        config, state = open_envelope(data, cls.name)
        arms = load_arms(config.get("arms"))
        try:
            policy = cls(
                arms,
                prior={arm.name: tuple(p) for arm, p in zip(arms, config["prior"], strict=True)},
                forgetting=config["forgetting"],
                discount=config["discount"],
                half_life=config["half_life"],
            )
            policy._default_prior = _pair(tuple(config["default_prior"]), "default_prior")
        except (KeyError, TypeError, ValueError) as exc:
            raise StateFormatError(f"malformed stored ThompsonSampling config: {exc}") from exc
        k = len(arms)
        policy._alpha = stored_floats(state, "alpha", k)
        policy._beta = stored_floats(state, "beta", k)
        if min(policy._alpha + policy._beta) <= 0:
            raise StateFormatError("stored posterior parameters must be > 0")
        last = state.get("last_update")
        if last is not None and not isinstance(last, (int, float)):
            raise StateFormatError(f"stored last_update must be a number or null, got {last!r}")
        policy._last_update = None if last is None else float(last)
        blocks = state.get("blocks")
        sizes = state.get("block_size")
        if not isinstance(blocks, list) or len(blocks) != k:
            raise StateFormatError("stored 'blocks' must hold one list of draws per arm")
        policy._blocks = []
        for block in blocks:
            if not isinstance(block, list) or not all(
                isinstance(x, float) and 0.0 <= x <= 1.0 for x in block
            ):
                raise StateFormatError(f"stored draws must be numbers in [0, 1], got {block!r}")
            policy._blocks.append(list(block))
        if (
            not isinstance(sizes, list)
            or len(sizes) != k
            or not all(isinstance(s, int) and 1 <= s <= _MAX_BLOCK for s in sizes)
        ):
            raise StateFormatError(f"stored 'block_size' is malformed: {sizes!r}")
        policy._block_size = list(sizes)
        policy._rng = rng_from_dict(state.get("rng", {}))
        return policy
