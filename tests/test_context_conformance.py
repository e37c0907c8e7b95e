"""The conformance suite (tests/test_conformance.py) run on the contextual policies.

Each policy is built from its ``_unit_test_params``; the suite's calls carry no
context, which a contextual policy treats as every variable missing.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pytest

from speechbandit import Arm, LinUCB, LogisticThompson, StratifiedThompson

from . import test_conformance as _suite


def _factory(cls: Any, params: dict[str, Any]) -> Any:
    def build(arms: Sequence[Arm], seed: int) -> Any:
        return cls(**{**params, "arms": arms, "seed": seed})

    return build


FACTORIES = {
    f"{cls.kind}-{i}": _factory(cls, params)
    for cls in (LogisticThompson, StratifiedThompson, LinUCB)
    for i, params in enumerate(cls._unit_test_params())
}

pytestmark = pytest.mark.parametrize("factory", FACTORIES.values(), ids=FACTORIES.keys())

globals().update({name: test for name, test in vars(_suite).items() if name.startswith("test_")})
