"""ContextSpec: the paper's coding, validation naming the culprit, missing variables, encoding."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, StateFormatError
from speechbandit.context import PAPER_CONTEXT, Categorical, ContextSpec, Continuous
from speechbandit.errors import ContextError
from speechbandit.paper import paper_tables

LEVELS = {name: PAPER_CONTEXT.levels(name) for name in PAPER_CONTEXT.names}
full_contexts = st.fixed_dictionaries({name: st.sampled_from(v) for name, v in LEVELS.items()})
partial_contexts = st.fixed_dictionaries(
    {}, optional={name: st.sampled_from(v) for name, v in LEVELS.items()}
)


def test_paper_context_codes_the_variables_as_the_paper_does() -> None:
    """Variables, levels and baselines are the GLM's (tables.json "glm")."""
    glm = paper_tables()["glm"]
    assert PAPER_CONTEXT.names == ("crowd", "group", "ask_direction", "motivation")
    for name in PAPER_CONTEXT.names:
        assert PAPER_CONTEXT.levels(name)[0] == glm["baselines"][name]
    assert list(PAPER_CONTEXT.levels("motivation")) == glm["motivation_levels"]
    assert PAPER_CONTEXT.levels("crowd") == ("no", "yes")
    assert PAPER_CONTEXT.levels("group") == ("group", "single")
    assert PAPER_CONTEXT.levels("ask_direction") == ("no", "yes")
    assert PAPER_CONTEXT.glm_columns(SPEECH_ARMS)[:6] == (
        "(Intercept)",
        "SD",
        "NC",
        "ND",
        "FC",
        "FD",
    )


def test_unknown_variable_names_variable_and_level() -> None:
    with pytest.raises(ContextError, match=r"'mood'.*'happy'.*crowd, group"):
        PAPER_CONTEXT.check({"crowd": "no", "mood": "happy"})
    with pytest.raises(ContextError, match="'mood'"):
        PAPER_CONTEXT.encode({"mood": "happy"})
    with pytest.raises(ContextError, match="'mood'"):
        PAPER_CONTEXT.level_indices({"mood": "happy"})


def test_unknown_level_names_variable_and_level() -> None:
    with pytest.raises(ContextError, match=r"'motivation' has no level 'shopping'.*education"):
        PAPER_CONTEXT.check({"motivation": "shopping"})
    with pytest.raises(ContextError, match=r"'group' has no level True"):
        PAPER_CONTEXT.encode({"group": True})  # group/single is not a yes/no variable
    with pytest.raises(ContextError, match=r"'crowd' has no level 1"):
        PAPER_CONTEXT.encode({"crowd": 1})
    assert issubclass(ContextError, InvalidArgumentError)


def test_booleans_stand_for_yes_and_no_and_none_is_missing() -> None:
    assert PAPER_CONTEXT.check({"crowd": True, "ask_direction": np.bool_(False)}) == {
        "crowd": "yes",
        "ask_direction": "no",
    }
    assert PAPER_CONTEXT.check({"crowd": None, "group": "single"}) == {"group": "single"}
    assert PAPER_CONTEXT.check(None) == {}
    with pytest.raises(ContextError):
        PAPER_CONTEXT.check(["crowd"])  # type: ignore[arg-type]


@given(full_contexts)
def test_a_full_context_encodes_to_its_indicators(context: dict[str, str]) -> None:
    """Intercept 1, then 1 exactly in the columns of the non-baseline levels."""
    x = PAPER_CONTEXT.encode(context)
    expected = {"intercept"} | {
        f"{k}={v}" for k, v in context.items() if v != PAPER_CONTEXT.levels(k)[0]
    }
    assert {c for c, v in zip(PAPER_CONTEXT.columns, x, strict=True) if v} == expected
    assert set(x.tolist()) <= {0.0, 1.0}


@given(partial_contexts)
def test_missing_variables_take_the_fill(context: dict[str, str]) -> None:
    """A missing variable's columns take ``fill`` (by default its uniform level shares)."""
    fill = np.linspace(0.1, 0.7, PAPER_CONTEXT.dimension)
    default = PAPER_CONTEXT.encode(context)
    filled = PAPER_CONTEXT.encode(context, fill=fill)
    owner = PAPER_CONTEXT.column_owner
    for j, column in enumerate(PAPER_CONTEXT.columns[1:], start=1):
        name = PAPER_CONTEXT.names[owner[j]]
        if name in context:
            assert default[j] == filled[j] == (1.0 if column == f"{name}={context[name]}" else 0.0)
        else:
            assert default[j] == 1.0 / len(LEVELS[name])
            assert filled[j] == fill[j]


@given(full_contexts, st.sampled_from([a.name for a in SPEECH_ARMS]))
def test_design_is_the_glm_row(context: dict[str, str], arm: str) -> None:
    """design(): arm dummy, main effects and arm x level columns of the paper's GLM."""
    columns = PAPER_CONTEXT.glm_columns(SPEECH_ARMS)
    row = PAPER_CONTEXT.design(arm, context, SPEECH_ARMS)
    assert row.shape == (len(columns),)
    levels = {f"{k}={v}" for k, v in context.items() if v != PAPER_CONTEXT.levels(k)[0]}
    expected = {"(Intercept)"} | levels
    if arm != "SC":
        expected |= {arm} | {f"{arm}:{level}" for level in levels}
    assert {c for c, v in zip(columns, row, strict=True) if v} == expected


def test_continuous_variables() -> None:
    spec = ContextSpec({"crowd": ("no", "yes"), "people": Continuous("people", center=2, scale=4)})
    assert spec.columns == ("intercept", "crowd=yes", "people")
    assert spec.encode({"people": 10, "crowd": "no"}).tolist() == [1.0, 0.0, 2.0]
    assert spec.encode({"crowd": "yes"}).tolist() == [1.0, 1.0, 0.0]  # people missing: 0
    with pytest.raises(ContextError, match="'people' is a number"):
        spec.encode({"people": "many"})
    with pytest.raises(ContextError, match="finite"):
        spec.encode({"people": float("nan")})
    with pytest.raises(ContextError, match="continuous"):
        spec.levels("people")


def test_stored_form_round_trips() -> None:
    spec = ContextSpec([Categorical("noise", ("low", "high")), Continuous("people", 1.0, 3.0)])
    for s in (spec, PAPER_CONTEXT):
        again = ContextSpec.from_dict(json.loads(json.dumps(s.to_dict())))
        assert again == s and hash(again) == hash(s) and repr(again) == repr(s)
    for bad in ({}, {"variables": 3}, {"variables": {"x": {"center": 0}}}, {"variables": {"x": 5}}):
        with pytest.raises(StateFormatError):
            ContextSpec.from_dict(bad)


@pytest.mark.parametrize(
    "variables",
    [
        {},
        {"crowd": ("no",)},
        {"crowd": ("no", "no")},
        {"crowd": "no,yes"},
        {"2crowd": ("no", "yes")},
        {"crowd": ("no", "a=b")},
        {"crowd": ("no", "")},
        [Categorical("x", ("a", "b")), Categorical("x", ("c", "d"))],
        [("x", ("a", "b"))],
        5,
    ],
)
def test_bad_specs_are_refused(variables: object) -> None:
    with pytest.raises(InvalidArgumentError):
        ContextSpec(variables)  # type: ignore[arg-type]


def test_continuous_scale_must_be_positive() -> None:
    with pytest.raises(InvalidArgumentError, match="scale"):
        Continuous("people", scale=0)
