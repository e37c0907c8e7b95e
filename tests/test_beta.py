"""The Beta value."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from scipy import stats

from speechbandit import Beta, InvalidArgumentError

from .strategies import beta_parameters


@given(beta_parameters, beta_parameters)
def test_moments_interval_and_pdf_match_scipy(a: float, b: float) -> None:
    """mean, var, interval, pdf and cdf agree with scipy.stats.beta."""
    dist, ref = Beta(a, b), stats.beta(a, b)
    assert dist.mean == pytest.approx(ref.mean(), rel=1e-12)
    assert dist.var == pytest.approx(ref.var(), rel=1e-9)
    assert dist.interval(0.9) == pytest.approx(ref.interval(0.9), rel=1e-7, abs=1e-12)
    points = np.linspace(0.01, 0.99, 7)
    assert np.allclose(dist.pdf(points), ref.pdf(points), rtol=1e-8, atol=1e-300)
    assert np.allclose(dist.cdf(points), ref.cdf(points), rtol=1e-8, atol=1e-12)


def test_sample_is_seeded_and_in_range() -> None:
    """Samples come from the generator given, in [0, 1]."""
    first = Beta(2, 3).sample(np.random.default_rng(5), size=100)
    again = Beta(2, 3).sample(np.random.default_rng(5), size=100)
    assert np.array_equal(first, again)
    assert np.all((first >= 0) & (first <= 1))
    assert isinstance(Beta(2, 3).sample(np.random.default_rng(1)), float)


@pytest.mark.parametrize("bad", [0, -1, float("nan"), float("inf"), "2", None, True])
def test_rejects_bad_parameters(bad: object) -> None:
    """Non-positive, non-finite or non-numeric parameters are errors."""
    with pytest.raises(InvalidArgumentError):
        Beta(bad, 1.0)  # type: ignore[arg-type]


def test_rejects_bad_arguments() -> None:
    """Levels outside (0, 1), points outside [0, 1] and a missing generator are errors."""
    dist = Beta(2, 2)
    for level in (0, 1, 1.5, float("nan")):
        with pytest.raises(InvalidArgumentError):
            dist.interval(level)
    with pytest.raises(InvalidArgumentError):
        dist.pdf(1.5)
    with pytest.raises(InvalidArgumentError):
        dist.sample(42)  # type: ignore[arg-type]
