"""Hypothesis strategies shared by the tests.

The general ones are speechbandit's public kit (:mod:`speechbandit.testing.strategies`),
re-exported here; this module adds only those about this project's own file
formats and devices (the interaction table, the Sota's axis ranges, the console's forms).
"""

from __future__ import annotations

from hypothesis import strategies as st

from speechbandit.testing.strategies import (
    arm_grids,
    arm_names,
    arm_sets,
    bad_rewards,
    beta_parameters,
    beta_states,
    contexts,
    forgetting_factors,
    ledger_steps,
    priors,
    reward_streams,
    rewards,
    transcripts,
)

__all__ = [
    "arm_grids",
    "arm_names",
    "arm_sets",
    "bad_rewards",
    "beta_parameters",
    "beta_states",
    "console_forms",
    "contexts",
    "forgetting_factors",
    "interaction_rows",
    "ledger_steps",
    "priors",
    "rate_maps",
    "reward_streams",
    "rewards",
    "sota_bad_angles",
    "sota_poses",
    "transcripts",
]


@st.composite
def interaction_rows(draw: st.DrawFn) -> dict[str, object]:
    """Valid rows of the analysis interaction table (as dicts of Python values)."""
    condition = draw(st.sampled_from(["R_u", "R_c", "R_t", "uniform"]))
    phase = "uniform" if condition == "uniform" else draw(st.sampled_from(["cold_start", "bandit"]))
    score = st.one_of(st.none(), st.sampled_from([0, 1]))
    return {
        "arm": draw(st.sampled_from(["SC", "SD", "NC", "ND", "FC", "FD", "X1"])),
        "phase": phase,
        "condition": condition,
        "R_u": draw(score),
        "R_c": draw(score),
        "R_t": draw(score),
        "rating": draw(st.one_of(st.none(), st.integers(1, 7))),
        "timestamp": draw(st.one_of(st.none(), st.integers(0, 2_000_000_000).map(float))),
        "propensity": draw(
            st.one_of(st.none(), st.floats(0.001, 1.0, allow_nan=False).map(lambda p: round(p, 6)))
        ),
        "crowd": draw(st.one_of(st.none(), st.sampled_from(["no", "yes"]))),
    }


# -- Sota (speechbandit.adapters.sota) ----------------------------------------

# The axis ranges, written out again on purpose rather than imported from
# speechbandit.adapters.sota.axes: a wrong range there must fail these tests.
_SOTA_RANGES = {
    "BODY_Y": (-61, 61),
    "L_SHOULDER": (-180, 60),
    "L_ELBOW": (-90, 65),
    "R_SHOULDER": (-60, 180),
    "R_ELBOW": (-65, 90),
    "HEAD_Y": (-85, 85),
    "HEAD_P": (-27, 5),
    "HEAD_R": (-30, 30),
}


@st.composite
def sota_poses(draw: st.DrawFn) -> dict[str, float]:
    """Valid Sota poses: one to eight axes, each at an angle within its range (degrees)."""
    axes = draw(
        st.lists(st.sampled_from(sorted(_SOTA_RANGES)), min_size=1, max_size=8, unique=True)
    )
    return {
        axis: draw(st.floats(*_SOTA_RANGES[axis], allow_nan=False).map(lambda v: round(v, 1)))
        for axis in axes
    }


@st.composite
def sota_bad_angles(draw: st.DrawFn) -> tuple[str, object]:
    """(axis, value) pairs no Sota pose may accept: out of range, NaN, infinite, not a number."""
    axis = draw(st.sampled_from(sorted(_SOTA_RANGES)))
    low, high = _SOTA_RANGES[axis]
    value = draw(
        st.one_of(
            st.floats(max_value=low, exclude_max=True, allow_nan=False),
            st.floats(min_value=high, exclude_min=True, allow_nan=False),
            st.just(float("nan")),
            st.just("10"),
            st.just(None),
            st.just(True),
        )
    )
    return axis, value


@st.composite
def rate_maps(draw: st.DrawFn, min_size: int = 1, max_size: int = 8) -> dict[str, float]:
    """Arm name -> success probability in [0, 1], names unique (for simulated environments)."""
    names = draw(
        st.lists(
            st.text("abcdefghijklmnopqrstuvwxyz", min_size=1, max_size=4),
            min_size=min_size,
            max_size=max_size,
            unique=True,
        )
    )
    return {name: draw(st.floats(min_value=0.0, max_value=1.0)) for name in names}


_FORM_KEYS = ("decision", "rating", "vote", "csrf", "token")


@st.composite
def console_forms(draw: st.DrawFn, good: dict[str, list[str]]) -> dict[str, str]:
    """Form fields for the console's POSTs: its field names or others, values good or garbage.

    ``good`` maps a field name to values that would be accepted (a real decision id, a CSRF
    token); each known field is present, with a good value, more often than not, so that many
    forms get deep into the handlers before they are accepted or refused.
    """
    garbage = st.one_of(
        st.text(max_size=30),
        st.sampled_from(["0", "1", "6", "7", "8", "6.0", "-1", "nan", "success", "failure"]),
        st.from_regex(r"[0-9A-Z]{26}", fullmatch=True),
    )
    form = {}
    for key in _FORM_KEYS:
        presence = draw(st.sampled_from(["good", "good", "good", "garbage", "absent"]))
        choices = good.get(key, [])
        if presence == "good" and choices:
            form[key] = draw(st.sampled_from(choices))
        elif presence != "absent":
            form[key] = draw(garbage)
    extra = draw(st.dictionaries(st.text(max_size=6), garbage, max_size=2))
    return {**extra, **form}
