"""UCB1 (Auer, Cesa-Bianchi and Fischer 2002)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import numpy.typing as npt

from ._index import IndexPolicy

__all__ = ["UCB1", "ucb1_index"]


def ucb1_index(
    means: npt.NDArray[np.float64],
    counts: npt.NDArray[np.float64],
    total: float | npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """mean + sqrt(2 ln(total) / count), element-wise (arrays of any shape)."""
    return means + np.sqrt(2.0 * np.log(np.maximum(total, 1.0)) / counts)


class UCB1(IndexPolicy):
    """UCB1: play the arm of highest ``mean + sqrt(2 ln t / n)``.

    ``t`` is the number of rewards received in all, ``n`` the arm's. Arms
    with no reward yet come first; ties are broken at random with ``seed``.

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, UCB1
    >>> policy = UCB1(SPEECH_ARMS, seed=3)
    >>> for arm in SPEECH_ARMS:
    ...     policy.update(arm, 1.0 if arm.name == "ND" else 0.0)
    >>> policy.select().name
    'ND'
    """

    kind: ClassVar[str] = "ucb1"
    stored_aliases: ClassVar[tuple[str, ...]] = ("UCB1",)

    def _index_values(
        self, means: npt.NDArray[np.float64], counts: npt.NDArray[np.float64], total: float
    ) -> npt.NDArray[np.float64]:
        return ucb1_index(means, counts, total)
