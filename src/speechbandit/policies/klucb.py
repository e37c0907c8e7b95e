"""Bernoulli KL-UCB (Garivier and Cappe 2011)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any, ClassVar, Final, Never

import numpy as np
import numpy.typing as npt

from ..arms import SPEECH_ARMS, Arm
from ..checks import number
from ._base import Seed, refuse_positional
from ._index import IndexPolicy

__all__ = ["KLUCB", "bernoulli_kl", "klucb_index"]

_EPS: Final = 1e-15
#: The exploration constant c of ``ln t + c ln ln t``.
_C: Final = number(low=0.0)


def bernoulli_kl(p: npt.ArrayLike, q: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """KL(Bernoulli(p) || Bernoulli(q)), element-wise."""
    from scipy import special

    p = np.clip(np.asarray(p, dtype=np.float64), 0.0, 1.0)
    q = np.clip(np.asarray(q, dtype=np.float64), _EPS, 1.0 - _EPS)
    return np.asarray(special.xlogy(p, p / q) + special.xlogy(1.0 - p, (1.0 - p) / (1.0 - q)))


def klucb_index(
    means: npt.NDArray[np.float64],
    counts: npt.NDArray[np.float64],
    total: float | npt.NDArray[np.float64],
    c: float = 0.0,
    iterations: int = 40,
) -> npt.NDArray[np.float64]:
    """The largest q >= mean with ``count * kl(mean, q) <= ln t + c ln ln t``.

    Found by bisection, element-wise over arrays of any shape; ``iterations``
    halvings leave an error below ``2 ** -iterations``.
    """
    t = np.maximum(np.asarray(total, dtype=np.float64), 1.0)
    log_t = np.log(t)
    budget = (log_t + c * np.log(np.maximum(log_t, 1.0))) / counts
    low = np.array(means, dtype=np.float64, copy=True)
    high = np.ones_like(low)
    for _ in range(iterations):
        middle = 0.5 * (low + high)
        inside = bernoulli_kl(means, middle) <= budget
        low = np.where(inside, middle, low)
        high = np.where(inside, high, middle)
    return low


class KLUCB(IndexPolicy):
    """KL-UCB for rewards in [0, 1]: the optimistic index is a KL ball's edge.

    ``c`` is the exploration constant of ``ln t + c ln ln t`` (0, the
    authors' recommendation in practice, by default). Arms with no reward yet
    come first; ties are broken at random with ``seed``.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, KLUCB
    >>> policy = KLUCB(SPEECH_ARMS, seed=3)
    >>> for arm in SPEECH_ARMS:
    ...     policy.update(arm, 1.0 if arm.name == "FC" else 0.0)
    >>> policy.select().name
    'FC'
    """

    kind: ClassVar[str] = "klucb"
    stored_aliases: ClassVar[tuple[str, ...]] = ("KLUCB",)

    def __init__(
        self, arms: Iterable[Arm], *positional: Never, seed: Seed = None, c: float = 0.0
    ) -> None:
        refuse_positional("KLUCB", positional)
        self._c: float = _C("c", c)
        super().__init__(arms, seed=seed)

    @classmethod
    def _unit_test_params(cls) -> Iterator[dict[str, Any]]:
        """Keyword arguments that build this policy, for the conformance suite."""
        yield {"arms": SPEECH_ARMS, "seed": 1}
        yield {"arms": SPEECH_ARMS, "c": 3.0, "seed": 1}

    def _index_values(
        self, means: npt.NDArray[np.float64], counts: npt.NDArray[np.float64], total: float
    ) -> npt.NDArray[np.float64]:
        return klucb_index(means, counts, total, self._c)

    @property
    def c(self) -> float:
        """The exploration constant."""
        return self._c
