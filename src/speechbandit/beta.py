"""The Beta distribution, as a small frozen value."""

from __future__ import annotations

from typing import Final

import attrs
import numpy as np
import numpy.typing as npt

from .checks import number
from .errors import InvalidArgumentError

__all__ = ["Beta", "valid_beta"]

_PARAMETER: Final = number(low=0.0, low_open=True)
_LEVEL: Final = number(low=0.0, high=1.0, low_open=True, high_open=True)
_SIZE: Final = number(integer=True, low=0)


def _parameter(value: object) -> float:
    """A Beta parameter: any finite real number > 0 (numpy scalars, fractions), as a float."""
    return _PARAMETER("a Beta parameter", value)


@attrs.frozen
class Beta:
    """A Beta(alpha, beta) distribution: a posterior over one arm's success rate.

    Examples
    --------
    >>> import numpy as np
    >>> posterior = Beta(3.0, 1.0)
    >>> posterior.mean, round(posterior.var, 4)
    (0.75, 0.0375)
    >>> [round(x, 3) for x in posterior.interval(0.9)]
    [0.368, 0.983]
    >>> round(posterior.pdf(0.5), 3)
    0.75
    >>> round(posterior.sample(np.random.default_rng(1)), 3)
    0.978
    """

    alpha: float = attrs.field(converter=_parameter)
    beta: float = attrs.field(converter=_parameter)

    @property
    def mean(self) -> float:
        """alpha / (alpha + beta)."""
        return self.alpha / (self.alpha + self.beta)

    @property
    def var(self) -> float:
        """The variance, alpha beta / ((alpha + beta)^2 (alpha + beta + 1))."""
        total = self.alpha + self.beta
        return self.alpha * self.beta / (total * total * (total + 1.0))

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        """The equal-tailed credible interval holding ``level`` of the mass."""
        from scipy import special

        tail = (1.0 - _LEVEL.check("level", level)) / 2.0
        low, high = special.betaincinv(self.alpha, self.beta, [tail, 1.0 - tail])
        return float(low), float(high)

    def pdf(self, x: npt.ArrayLike) -> float | npt.NDArray[np.float64]:
        """The density at ``x`` (a number or an array of points in [0, 1])."""
        from scipy import special

        points = _points(x)
        if not np.all(np.isfinite(points)) or np.any((points < 0) | (points > 1)):
            raise InvalidArgumentError(f"pdf points must lie in [0, 1], got {x!r}")
        with np.errstate(divide="ignore", invalid="ignore"):
            log_density = (
                special.xlogy(self.alpha - 1.0, points)
                + special.xlog1py(self.beta - 1.0, -points)
                - special.betaln(self.alpha, self.beta)
            )
        density = np.exp(log_density)
        return float(density) if density.ndim == 0 else density

    def cdf(self, x: npt.ArrayLike) -> float | npt.NDArray[np.float64]:
        """P(theta <= x)."""
        from scipy import special

        points = _points(x)
        if not np.all(np.isfinite(points)):
            raise InvalidArgumentError(f"cdf points must be finite, got {x!r}")
        values = special.betainc(self.alpha, self.beta, np.clip(points, 0.0, 1.0))
        return float(values) if np.ndim(values) == 0 else np.asarray(values)

    def sample(
        self, rng: np.random.Generator, size: int | None = None
    ) -> float | npt.NDArray[np.float64]:
        """Draw from the distribution with the given generator."""
        if not isinstance(rng, np.random.Generator):
            raise InvalidArgumentError(f"sample needs a numpy.random.Generator, got {rng!r}")
        if size is None:
            return float(rng.beta(self.alpha, self.beta))
        draws: npt.NDArray[np.float64] = rng.beta(
            self.alpha, self.beta, size=_SIZE.check("size", size)
        )
        return draws


def _points(x: npt.ArrayLike) -> npt.NDArray[np.float64]:
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidArgumentError(f"points must be numbers in [0, 1], got {x!r}") from exc


def valid_beta(alpha: float, beta: float) -> Beta:
    """``Beta(alpha, beta)`` of parameters a policy keeps valid, checked without conversion.

    A policy's posterior snapshot makes one per arm on every decision; the
    full converter (any real number type) costs several times more.
    """
    if (
        type(alpha) is not float
        or type(beta) is not float
        or not (0.0 < alpha < _INF and 0.0 < beta < _INF)
    ):
        return Beta(alpha, beta)
    made = object.__new__(Beta)
    object.__setattr__(made, "alpha", alpha)
    object.__setattr__(made, "beta", beta)
    return made


_INF: Final = float("inf")
