"""Inter-coder agreement: Cohen's and Fleiss' kappa against hand-worked values."""

from __future__ import annotations

from pathlib import Path

import pytest

from speechbandit.analysis import agreement, cohen_kappa, fleiss_kappa, read_codes

pytest.importorskip("statsmodels")

# Fleiss (1971) as worked on Wikipedia: 10 items, 14 raters, 5 categories, kappa = 0.210.
FLEISS_COUNTS = [
    [0, 0, 0, 0, 14],
    [0, 2, 6, 4, 2],
    [0, 0, 3, 5, 6],
    [0, 3, 9, 2, 0],
    [2, 2, 8, 1, 1],
    [7, 7, 0, 0, 0],
    [3, 2, 6, 3, 0],
    [2, 5, 3, 2, 2],
    [6, 5, 2, 1, 0],
    [0, 2, 2, 3, 7],
]


def test_cohen_kappa_by_hand() -> None:
    """Cohen's kappa equals (p_o - p_e) / (1 - p_e) computed by hand."""
    a = ["x", "x", "y", "y", "z", "x", "y", "z", "z", "x"]
    b = ["x", "y", "y", "y", "z", "x", "x", "z", "y", "x"]
    observed = sum(u == v for u, v in zip(a, b, strict=True)) / len(a)
    expected = sum(a.count(c) * b.count(c) for c in "xyz") / len(a) ** 2
    result = cohen_kappa(a, b)
    assert result.kappa == pytest.approx((observed - expected) / (1 - expected))
    assert result.lower < result.kappa < result.upper
    assert (result.method, result.n_items, result.categories) == ("cohen", 10, ("x", "y", "z"))
    assert cohen_kappa(a, a).kappa == pytest.approx(1.0)


def test_fleiss_kappa_worked_example() -> None:
    """Fleiss' kappa reproduces the classic worked example (0.210)."""
    items = [[str(c) for c, count in enumerate(row) for _ in range(count)] for row in FLEISS_COUNTS]
    result = fleiss_kappa(items)
    assert round(result.kappa, 3) == 0.210
    assert (result.n_items, result.n_coders) == (10, 14)
    assert agreement(items).method == "fleiss"
    assert agreement([[r[0], r[1]] for r in items]).method == "cohen"


def test_read_codes_and_validation(tmp_path: Path) -> None:
    """A coding CSV loads complete rows; mismatched or degenerate codes raise errors."""
    path = tmp_path / "codes.csv"
    path.write_text("coder1,coder2\nfunction,function\ncuriosity,\neducation,function\n")
    coders, rows = read_codes(path)
    assert coders == ("coder1", "coder2") and rows == [
        ["function", "function"],
        ["education", "function"],
    ]
    with pytest.raises(ValueError, match="same items"):
        cohen_kappa(["a", "b"], ["a"])
    with pytest.raises(ValueError, match="same category"):
        cohen_kappa(["a", "a"], ["a", "a"])
    with pytest.raises(ValueError, match="expected 3"):
        fleiss_kappa([["a", "b", "a"], ["a", "b"]])
    with pytest.raises(ValueError, match="non-empty"):
        fleiss_kappa([["a", "", "b"]])
    bad = tmp_path / "bad.csv"
    bad.write_text("only\na\n")
    with pytest.raises(ValueError, match="at least two coder"):
        read_codes(bad)
