"""Beta-Bernoulli Thompson sampling, as in the field study, with forgetting."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from typing import Any, ClassVar, Final, Literal, Never

import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..beta import Beta, valid_beta
from ..checks import check_choice, number
from ..errors import InvalidArgumentError, StateFormatError
from ..propensity import MAX_PARAMETER, MIN_PARAMETER, thompson_propensities
from ..protocols import Context
from ._base import (
    FORGETTING,
    ArmSet,
    Seed,
    check_context,
    check_reward,
    check_timestamp,
    is_seed,
    make_rng,
    refuse_positional,
    rng_from_dict,
    rng_to_dict,
    stored_count,
    stored_floats,
)
from ._registry import PolicyTags

__all__ = ["ThompsonSampling"]

Prior = tuple[float, float] | Beta
Discount = Literal["played", "all"]

# Draws for arms whose posterior has not changed are made in blocks, up to this
# many at a time: every draw is still used once, from the current posterior.
_MAX_BLOCK: Final = 64
# An arm with a parameter below this draws in logit space (see select), where
# its draws cannot round to exactly 0 or 1.
_SMALL: Final = 1.0
# Logit draws are kept finite (JSON-ready); no draw of an arm in range reaches this.
_HUGE: Final = 1e300
_PARAMETER: Final = number(low=MIN_PARAMETER, high=MAX_PARAMETER)
_HALF_LIFE: Final = number(low=0.0, low_open=True)
_DISCOUNTS: Final = ("played", "all")


def _pair(prior: object, what: str) -> tuple[float, float]:
    if isinstance(prior, Beta):
        return _PARAMETER(f"{what} alpha", prior.alpha), _PARAMETER(f"{what} beta", prior.beta)
    if isinstance(prior, (tuple, list)) and len(prior) == 2:
        return _PARAMETER(f"{what} alpha", prior[0]), _PARAMETER(f"{what} beta", prior[1])
    raise InvalidArgumentError(
        f"{what!r} must be a pair (alpha, beta) of numbers in "
        f"[{MIN_PARAMETER}, {MAX_PARAMETER:g}] or a Beta, got {prior!r}"
    )


def _logit(x: float) -> float:
    """log(x / (1 - x)), kept within +-_HUGE (x = 0 or 1 is a draw a few ulps from the edge)."""
    if 0.0 < x < 1.0:
        return math.log(x) - math.log1p(-x)
    return _HUGE if x >= 1.0 else -_HUGE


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

    Every parameter stays in ``[MIN_PARAMETER, MAX_PARAMETER]``
    (:mod:`speechbandit.propensity`: 1e-3 and 1e9), the range in which
    :meth:`propensities` is exact: priors outside it are refused, forgetting
    never shrinks a parameter below 1e-3, and an update that would take one
    above 1e9 is refused.

    Parameters
    ----------
    arms : iterable of Arm
        The arms, names unique.
    prior : (alpha, beta), Beta, or mapping of arm or arm name to either
        The prior of every arm, or of each arm (a mapping must name every arm).
    forgetting : float
        lambda in (0, 1]: how much of the old evidence an update keeps.
    seed : int, SeedSequence, Generator or None, keyword-only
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

    Notes
    -----
    Draws are exact: every one comes from its arm's current posterior. Draws
    for arms that were not updated are made ahead in blocks (1, 2, 4, ...
    64 after each update), which costs fewer numpy calls and changes nothing
    in distribution. An arm with a parameter below 1 draws the logit
    ``log G_alpha - log G_beta`` of its Beta variate from two log-gamma
    variates (``log G_a = log G_{a+1} + log(U) / a`` for ``a < 1``), so its
    draws never round to exactly 1.0 or 0.0 and the comparison follows the
    distributions; any exact tie left is broken uniformly at random.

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
    >>> policy.kind
    'thompson'
    """

    kind: ClassVar[str] = "thompson"
    stored_aliases: ClassVar[tuple[str, ...]] = ("ThompsonSampling",)
    __policy_tags__: ClassVar[PolicyTags] = PolicyTags(
        bayesian=True, beta_update=True, forgetting=True
    )

    def __init__(
        self,
        arms: Iterable[Arm],
        prior: Prior | Mapping[Arm | str, Prior] = (1.0, 1.0),
        forgetting: float = 1.0,
        *positional: Never,
        seed: Seed = None,
        discount: Discount = "played",
        half_life: float | None = None,
    ) -> None:
        refuse_positional("ThompsonSampling", positional)
        if is_seed(prior):
            raise InvalidArgumentError(
                f"ThompsonSampling's seed is keyword-only: write ThompsonSampling(arms, "
                f"seed={prior!r}) (the second positional argument is the prior)"
            )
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
        self._forgetting = FORGETTING("forgetting", forgetting)
        self._discount: Discount = check_choice("discount", discount, _DISCOUNTS)
        if discount == "all" and self._forgetting == 1.0 and half_life is None:
            raise InvalidArgumentError(
                "discount='all' needs forgetting < 1 (or a half_life): with neither it does nothing"
            )
        self._half_life = None if half_life is None else _HALF_LIFE("half_life", half_life)
        self._played_only = self._half_life is None and self._discount == "played"
        self._last_update: float | None = None
        self._alpha0 = [a for a, _ in priors]
        self._beta0 = [b for _, b in priors]
        self._alpha = list(self._alpha0)
        self._beta = list(self._beta0)
        self._rng = make_rng(seed)
        self._blocks: list[list[float]] = [[] for _ in self._arms]
        self._block_size = [1] * len(self._arms)
        self._drawn = [0] * len(self._arms)
        self._recount()

    def _recount(self) -> None:
        """Mark the arms that draw in logit space (a parameter below 1)."""
        self._logit = [min(a, b) < _SMALL for a, b in zip(self._alpha, self._beta, strict=True)]
        self._logits = sum(self._logit)

    def __repr__(self) -> str:
        names = ", ".join(arm.name for arm in self._arms)
        options = f"forgetting={self._forgetting}"
        if self._discount != "played":
            options += f", discount={self._discount!r}"
        if self._half_life is not None:
            options += f", half_life={self._half_life}"
        return f"ThompsonSampling(arms=[{names}], {options})"

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        """Keyword arguments that build this policy, for the conformance suite."""
        yield {"arms": SPEECH_ARMS, "seed": 1}
        yield {"arms": SPEECH_ARMS, "forgetting": 0.9, "seed": 1}
        yield {
            "arms": SPEECH_ARMS,
            "prior": (2.0, 3.0),
            "forgetting": 0.95,
            "discount": "all",
            "seed": 1,
        }
        # So long a half-life that wall-clock gaps in a test decay nothing.
        yield {"arms": SPEECH_ARMS, "half_life": 1e20, "seed": 1}
        # Parameters below 1: draws in logit space.
        yield {"arms": SPEECH_ARMS, "prior": (0.5, 0.5), "forgetting": 0.7, "seed": 1}

    # -- choosing -----------------------------------------------------------

    def select(
        self, context: Context | None = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> Arm:
        """Draw from every (allowed) arm's posterior and return the arm of the largest draw.

        Exact ties (possible only between draws that round alike) are broken
        uniformly at random.
        """
        if context is not None:
            check_context(context)
        positions = self._every if allowed is None else self._positions(allowed)
        if self._logits:
            return self._arms[self._select_logits(positions)]
        blocks = self._blocks
        best = -1.0
        choice = 0
        ties = 1
        for i in positions:
            block = blocks[i]
            if block:
                draw = block.pop()
            else:
                sizes = self._block_size
                size = sizes[i]
                self._drawn[i] += size
                if size == 1:
                    draw = self._rng.beta(self._alpha[i], self._beta[i])
                    sizes[i] = 2
                else:
                    block = self._rng.beta(self._alpha[i], self._beta[i], size).tolist()
                    draw = block.pop()
                    blocks[i] = block
                    sizes[i] = size if size >= 32 else 2 * size  # up to _MAX_BLOCK
            if draw >= best:
                if draw > best:
                    best = draw
                    choice = i
                    ties = 1
                else:
                    ties += 1
                    if self._rng.random() * ties < 1.0:
                        choice = i
        return self._arms[choice]

    def _select_logits(self, positions: Sequence[int]) -> int:
        """:meth:`select` on the logit scale, when some arm has a parameter below 1."""
        blocks, sizes, logit = self._blocks, self._block_size, self._logit
        best, choice, ties = -math.inf, 0, 1
        for i in positions:
            block = blocks[i]
            if not block:
                size = sizes[i]
                self._drawn[i] += size
                block = self._draws(i, size)
                sizes[i] = size if size >= _MAX_BLOCK // 2 else 2 * size
                blocks[i] = block
            draw = block.pop() if logit[i] else _logit(block.pop())
            if draw >= best:
                if draw > best:
                    best, choice, ties = draw, i, 1
                else:
                    ties += 1
                    if self._rng.random() * ties < 1.0:
                        choice = i
        return choice

    def _draws(self, i: int, size: int) -> list[float]:
        """``size`` draws of arm ``i``: Beta variates, or their logits for a logit arm."""
        a, b = self._alpha[i], self._beta[i]
        rng = self._rng
        if not self._logit[i]:
            plain: list[float] = rng.beta(a, b, size).tolist()
            return plain
        with np.errstate(divide="ignore", over="ignore"):
            log_ga = np.log(rng.standard_gamma(a + 1.0 if a < 1.0 else a, size))
            if a < 1.0:
                log_ga += np.log1p(-rng.random(size)) / a
            log_gb = np.log(rng.standard_gamma(b + 1.0 if b < 1.0 else b, size))
            if b < 1.0:
                log_gb += np.log1p(-rng.random(size)) / b
            draws = log_ga - log_gb
        np.nan_to_num(draws, copy=False, nan=0.0, posinf=_HUGE, neginf=-_HUGE)
        np.clip(draws, -_HUGE, _HUGE, out=draws)
        values: list[float] = draws.tolist()
        return values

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
        defaults to now. A refused update changes nothing.
        """
        try:
            i = self._lookup[arm]
        except (KeyError, TypeError):
            i = self._index(arm)  # the UnknownArmError
        r = reward if type(reward) is float and 0.0 <= reward <= 1.0 else check_reward(reward)
        if context is not None:
            check_context(context)
        if timestamp is not None:
            check_timestamp(timestamp)
        if not self._played_only:
            self._update_all(i, r, timestamp)
            return
        alpha = self._alpha
        beta = self._beta
        lam = self._forgetting
        if lam == 1.0:
            a = alpha[i] + r
            b = beta[i] + (1.0 - r)
            if a > 1e9 or b > 1e9:  # MAX_PARAMETER
                raise self._too_much(i)
        else:  # lambda * x + r <= max(x, 1 / (1 - lambda)): never above the range
            a = lam * alpha[i] + r
            b = lam * beta[i] + (1.0 - r)
            if a < MIN_PARAMETER:
                a = MIN_PARAMETER
            if b < MIN_PARAMETER:
                b = MIN_PARAMETER
        alpha[i] = a
        beta[i] = b
        # _renew(i), inlined: this is the hot path.
        blocks = self._blocks
        drawn = self._drawn
        used = drawn[i] - len(blocks[i])
        blocks[i] = []
        drawn[i] = 0
        self._block_size[i] = 1 if used <= 1 else (used if used < 64 else 64)  # _MAX_BLOCK
        if lam != 1.0 or self._logits:  # plain updates only grow parameters: never small again
            small = a < _SMALL or b < _SMALL
            if small != self._logit[i]:
                self._logit[i] = small
                self._logits += 1 if small else -1

    def _renew(self, i: int) -> None:
        """Drop arm ``i``'s pre-drawn draws after its posterior changed.

        Its next block is as large as the number of draws it used since its
        previous change (1 for an arm played every round: one scalar draw;
        more for an arm drawn many times between its updates), doubling from
        there while the posterior stays put.
        """
        used = self._drawn[i] - len(self._blocks[i])
        self._blocks[i] = []
        self._block_size[i] = 1 if used <= 1 else (used if used < _MAX_BLOCK else _MAX_BLOCK)
        self._drawn[i] = 0

    def _too_much(self, i: int) -> InvalidArgumentError:
        return InvalidArgumentError(
            f"arm {self._arms[i].name!r} has {self._alpha[i] + self._beta[i]:g} of evidence: "
            f"one more update would take a parameter above {MAX_PARAMETER:g}, the largest "
            "ThompsonSampling keeps (use forgetting < 1 for such long runs)"
        )

    def _update_all(self, i: int, r: float, timestamp: float | datetime | None) -> None:
        """An update that shrinks every arm (``discount='all'`` or ``half_life``)."""
        lam = self._forgetting
        discount_all = self._discount == "all"
        keep = [1.0] * len(self._arms)
        last = self._last_update
        if self._half_life is not None:
            now = check_timestamp(timestamp)
            if last is not None and now > last:
                keep = [0.5 ** ((now - last) / self._half_life)] * len(keep)
            last = now if last is None else max(now, last)
        if discount_all:
            keep = [k * lam for k in keep]
        alpha0, beta0 = self._alpha0, self._beta0
        alpha = [a0 + k * (a - a0) for a, a0, k in zip(self._alpha, alpha0, keep, strict=True)]
        beta = [b0 + k * (b - b0) for b, b0, k in zip(self._beta, beta0, keep, strict=True)]
        if discount_all:
            alpha[i] += r
            beta[i] += 1.0 - r
        else:
            alpha[i] = max(lam * alpha[i] + r, MIN_PARAMETER)
            beta[i] = max(lam * beta[i] + (1.0 - r), MIN_PARAMETER)
        if alpha[i] > MAX_PARAMETER or beta[i] > MAX_PARAMETER:
            raise self._too_much(i)
        changed = [
            j for j in range(len(alpha)) if alpha[j] != self._alpha[j] or beta[j] != self._beta[j]
        ]
        self._alpha, self._beta, self._last_update = alpha, beta, last
        for j in changed:
            self._renew(j)
        self._recount()

    # -- reading ------------------------------------------------------------

    def posterior(self, arm: Arm | str) -> Beta:
        """The current Beta posterior of ``arm``."""
        i = self._index(arm)
        return Beta(self._alpha[i], self._beta[i])

    def posteriors(self) -> dict[str, Beta]:
        """Every arm's posterior, by arm name."""
        return {
            arm.name: valid_beta(a, b)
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
        self._drawn.append(0)
        self._attach(checked)
        self._recount()

    def _shrink(self, position: int) -> None:
        for values in (
            self._alpha0,
            self._beta0,
            self._alpha,
            self._beta,
            self._blocks,
            self._block_size,
            self._drawn,
        ):
            del values[position]

    def remove_arm(self, arm: Arm | str) -> None:
        """Remove an arm and everything learnt about it."""
        super().remove_arm(arm)
        self._recount()

    # -- stored form --------------------------------------------------------

    @property
    def discount(self) -> Discount:
        """Which arms forget at an update: ``"played"`` or ``"all"``."""
        return self._discount

    @property
    def half_life(self) -> float | None:
        """The wall-clock half-life of the evidence, in seconds (None: none)."""
        return self._half_life

    def _config_value(self, name: str) -> Any:
        # The prior is stored per arm: an arm added later may start from its own.
        if name == "prior":
            return [[a, b] for a, b in zip(self._alpha0, self._beta0, strict=True)]
        return super()._config_value(name)

    @classmethod
    def _load_config_value(cls, name: str, value: Any, arms: list[Arm]) -> Any:
        if name == "prior":
            if not isinstance(value, list) or len(value) != len(arms):
                raise StateFormatError(f"stored 'prior' must hold one pair per arm, got {value!r}")
            return {arm.name: p for arm, p in zip(arms, value, strict=True)}
        return super()._load_config_value(name, value, arms)

    def config(self) -> dict[str, Any]:
        """What defines this policy, apart from what it has learnt (JSON-ready).

        The ``__init__`` parameters but ``seed``, the prior per arm, and after
        it the ``default_prior`` an added arm starts from.
        """
        config = super().config()
        head = {"arms": config.pop("arms"), "prior": config.pop("prior")}
        return {**head, "default_prior": list(self._default_prior), **config}

    @classmethod
    def _from_config(cls, config: Mapping[str, Any]) -> Any:
        policy = super()._from_config(config)
        try:
            policy._default_prior = _pair(config.get("default_prior"), "default_prior")
        except InvalidArgumentError as exc:
            raise StateFormatError(f"malformed stored ThompsonSampling config: {exc}") from exc
        return policy

    def _state(self) -> dict[str, Any]:
        return {
            "alpha": list(self._alpha),
            "beta": list(self._beta),
            "last_update": self._last_update,
            "rng": rng_to_dict(self._rng),
            # Pre-drawn draws: Beta variates, or logits for arms with a parameter below 1.
            "blocks": [list(block) for block in self._blocks],
            "block_size": list(self._block_size),
            "drawn": list(self._drawn),
            "logit_blocks": True,
        }

    def _load_state(self, state: Mapping[str, Any]) -> None:
        k = len(self._arms)
        alpha = stored_floats(state, "alpha", k, low=MIN_PARAMETER, high=MAX_PARAMETER)
        beta = stored_floats(state, "beta", k, low=MIN_PARAMETER, high=MAX_PARAMETER)
        last = state.get("last_update")
        if last is not None and not (type(last) in (int, float) and math.isfinite(last)):
            raise StateFormatError(
                f"stored last_update must be a finite number or null, got {last!r}"
            )
        blocks = state.get("blocks")
        sizes = state.get("block_size")
        if not isinstance(blocks, list) or len(blocks) != k:
            raise StateFormatError("stored 'blocks' must hold one list of draws per arm")
        logit_blocks = state.get("logit_blocks", False)
        if not isinstance(logit_blocks, bool):
            raise StateFormatError(
                f"stored 'logit_blocks' must be true or false, got {logit_blocks!r}"
            )
        restored = []
        for a, b, block in zip(alpha, beta, blocks, strict=True):
            logit = min(a, b) < _SMALL
            if not isinstance(block, list) or len(block) > _MAX_BLOCK:
                raise StateFormatError(f"stored draws must be a list of numbers, got {block!r}")
            if logit and logit_blocks:
                ok = all(type(x) is float and -_HUGE <= x <= _HUGE for x in block)
            else:
                ok = all(type(x) is float and 0.0 <= x <= 1.0 for x in block)
            if not ok:
                raise StateFormatError(f"stored draws are malformed: {block!r}")
            # Stores written before logit draws hold Beta variates: the same draws, rescaled.
            restored.append(
                [_logit(x) for x in block] if logit and not logit_blocks else list(block)
            )
        if not isinstance(sizes, list) or len(sizes) != k:
            raise StateFormatError(f"stored 'block_size' is malformed: {sizes!r}")
        for size in sizes:
            if stored_count(size, "block_size", high=_MAX_BLOCK) < 1:
                raise StateFormatError(f"stored 'block_size' is malformed: {sizes!r}")
        self._alpha, self._beta = alpha, beta
        self._last_update = None if last is None else float(last)
        drawn = state.get("drawn", [len(block) for block in restored])
        if not isinstance(drawn, list) or len(drawn) != k:
            raise StateFormatError(f"stored 'drawn' is malformed: {drawn!r}")
        for count, block in zip(drawn, restored, strict=True):
            if stored_count(count, "drawn") < len(block):
                raise StateFormatError(f"stored 'drawn' is malformed: {drawn!r}")
        self._blocks = restored
        self._block_size = list(sizes)
        self._drawn = list(drawn)
        self._rng = rng_from_dict(state.get("rng"))
        self._recount()
