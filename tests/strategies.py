"""Hypothesis strategies shared by the tests."""

from __future__ import annotations

from hypothesis import strategies as st

from speechbandit import NamedArm

#: Rewards a policy must accept: binary votes and observer shares.
rewards = st.one_of(
    st.sampled_from([0.0, 1.0]),
    st.sampled_from([0.0, 1 / 3, 2 / 3, 1.0]),
    st.floats(min_value=0.0, max_value=1.0, allow_nan=False),
)

#: Values no policy may accept as a reward.
bad_rewards = st.one_of(
    st.just(float("nan")),
    st.just(float("inf")),
    st.just(float("-inf")),
    st.floats(min_value=1.0, exclude_min=True, allow_infinity=False),
    st.floats(max_value=0.0, exclude_max=True, allow_infinity=False),
    st.just("1"),
    st.just(None),
    st.just([1.0]),
)

#: A Beta parameter, from tiny to well past a deployment's worth of evidence.
beta_parameters = st.floats(min_value=0.05, max_value=500.0, allow_nan=False)

#: (alpha, beta) priors.
priors = st.tuples(beta_parameters, beta_parameters)

#: Forgetting factors strictly below 1.
forgetting_factors = st.floats(min_value=0.5, max_value=0.999)


@st.composite
def arm_sets(draw: st.DrawFn, min_size: int = 1, max_size: int = 8) -> list[NamedArm]:
    """Arm lists with unique names."""
    names = draw(
        st.lists(
            st.text("abcdefghijklmnopqrstuvwxyzABCDEFGH0123456789-_", min_size=1, max_size=6),
            min_size=min_size,
            max_size=max_size,
            unique=True,
        )
    )
    return [NamedArm(name) for name in names]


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
