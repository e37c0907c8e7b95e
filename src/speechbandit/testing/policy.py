"""``check_policy``: the laws every speechbandit policy obeys, runnable against yours.

Each law is a Hypothesis property (or, for the statistical one, a fixed seeded
experiment). :func:`check_policy` runs them all and returns a
:class:`~speechbandit.testing.ConformanceReport`; a broken law raises
:class:`~speechbandit.testing.ConformanceError` with the smallest
counterexample Hypothesis found.
"""

from __future__ import annotations

import copy
import json
import math
import pickle
import re
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from datetime import datetime
from typing import Any

import attrs
import numpy as np
from hypothesis import HealthCheck, Phase, given
from hypothesis import settings as Settings
from hypothesis import strategies as st

from ..arms import NamedArm
from ..errors import InvalidArgumentError, InvalidRewardError, UnknownArmError
from ..policies._registry import PolicyTags, policy_tags
from ..protocols import NO_REWARD, BayesianPolicy, PersistentPolicy, Policy
from . import strategies as sbst
from .errors import ConformanceError
from .report import ConformanceReport, LawResult, Skip, run_law

__all__ = [
    "POLICY_LAWS",
    "PolicyLaw",
    "PolicyTags",
    "SeededFactory",
    "check_policy",
    "parametrize_with_laws",
    "policy_tags",
    "yield_laws",
]

#: Builds the policy under test from a seed: ``factory(seed=0)`` (the simulator's
#: ``(arms, seed)`` factory is :data:`speechbandit.sim.PolicyFactory`).
SeededFactory = Callable[..., Any]


def __getattr__(name: str) -> Any:
    if name == "PolicyFactory":  # one name, one call shape: the simulator's
        import warnings

        warnings.warn(
            "speechbandit.testing.policy.PolicyFactory is renamed SeededFactory "
            "(speechbandit.sim.PolicyFactory is the (arms, seed) factory)",
            DeprecationWarning,
            stacklevel=2,
        )
        return SeededFactory
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Every law :func:`check_policy` knows, in the order it runs them.
POLICY_LAWS: tuple[str, ...] = (
    "is a policy",
    "selections are arms of the policy and of allowed",
    "same seed, same sequence",
    "refused calls change nothing",
    "update by name equals update by arm",
    "propensities are a distribution over the arms",
    "propensities match selection frequencies",
    "to_dict/from_dict continues exactly",
    "pickle and deepcopy continue exactly",
    "arms can be added and removed",
    "conjugate update",
    "forgetting update",
    "half-life forgetting",
)

_T0 = 1_700_000_000.0  # the timestamps the laws pass to update(), one second apart


def _default_settings() -> Settings:
    return Settings(
        max_examples=25,
        deadline=None,
        derandomize=True,
        database=None,
        # No "explain" phase: it traces coverage, slow, and the laws explain themselves.
        phases=[Phase.explicit, Phase.generate, Phase.shrink],
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


class _Subject:
    """The factory under test, and what the laws learn about its policies up front."""

    def __init__(
        self,
        factory: SeededFactory,
        contexts: st.SearchStrategy[Any] | None,
        settings: Settings,
    ) -> None:
        self.factory = factory
        self.settings = settings
        sample = factory(seed=0)
        self.sample = sample
        self.tags = _declared_tags(sample)
        arms = getattr(sample, "arms", ())
        self.names: list[str] = [getattr(a, "name", repr(a)) for a in arms]
        if contexts is None:
            spec = getattr(sample, "context_spec", None) or getattr(sample, "spec", None)
            if spec is not None and hasattr(spec, "variables"):
                contexts = st.one_of(st.none(), sbst.contexts(spec))
            else:  # a policy without contexts checks and ignores any mapping
                contexts = st.sampled_from([None, {}, {"crowd": "yes", "noise": 0.4}])
        self.contexts = contexts

    def build(self, seed: int) -> Any:
        return self.factory(seed=seed)

    def given(self, **strategies: st.SearchStrategy[Any]) -> Callable[..., Any]:
        def decorate(test: Callable[..., None]) -> Callable[[], None]:
            return self.settings(given(**strategies)(test))

        return decorate

    # Strategies over this policy's arms.
    def allowed(self) -> st.SearchStrategy[list[str] | None]:
        return st.one_of(st.none(), st.lists(st.sampled_from(self.names), min_size=1, unique=True))

    def rounds(self, max_size: int = 30) -> st.SearchStrategy[list[tuple[Any, Any, Any]]]:
        """(context, allowed, reward) per round."""
        reward = st.one_of(sbst.rewards, st.just(NO_REWARD))
        return st.lists(st.tuples(self.contexts, self.allowed(), reward), max_size=max_size)


def play(policy: Any, rounds: Sequence[tuple[Any, Any, Any]], start: int = 0) -> list[str]:
    """select/update over ``rounds``; the names chosen. NO_REWARD means no update."""
    chosen = []
    for i, (context, allowed, reward) in enumerate(rounds):
        arm = policy.select(context, allowed=allowed)
        chosen.append(arm.name)
        if reward is not NO_REWARD:
            policy.update(arm, reward, context=context, timestamp=_T0 + start + i)
    return chosen


def _fingerprint(policy: Any) -> str | None:
    to_dict = getattr(policy, "to_dict", None)
    if not callable(to_dict):
        return None
    return json.dumps(to_dict(), sort_keys=True, default=repr)


def _future(subject: _Subject, seed: int) -> list[tuple[Any, Any, Any]]:
    rng = np.random.default_rng(seed)
    return [(None, None, float(rng.random() < 0.5)) for _ in range(20)]


def _same_state(subject: _Subject, policy: Any, twin: Any, seed: int, what: str) -> None:
    assert _fingerprint(policy) == _fingerprint(twin), f"{what} changed the stored form"
    future = _future(subject, seed)
    assert play(policy, future, 1000) == play(twin, future, 1000), (
        f"{what} changed the policy's future choices"
    )


def _declared_tags(policy: Any) -> PolicyTags:
    """The policy's tags; a class that declares something malformed fails the laws."""
    try:
        return policy_tags(policy)
    except InvalidArgumentError:
        return PolicyTags(stored_form=False)


def _innermost(policy: Any) -> Any:
    seen = 0
    while seen < 10 and hasattr(policy, "policy") and isinstance(policy.policy, Policy):
        policy = policy.policy
        seen += 1
    return policy


def _update_rule(policy: Any) -> dict[str, Any] | None:
    """The update the policy declares in its config(): forgetting, discount, half_life."""
    inner = _innermost(policy)
    config = getattr(inner, "config", None)
    if not callable(config):
        return None
    declared = config()
    if not isinstance(declared, Mapping) or "forgetting" not in declared:
        return None
    return {
        "forgetting": float(declared["forgetting"]),
        "discount": declared.get("discount", "played"),
        "half_life": declared.get("half_life"),
        "prior": getattr(inner, "prior", None),
    }


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


# -- the laws -------------------------------------------------------------------


def _is_a_policy(s: _Subject) -> None:
    policy = s.sample
    assert isinstance(policy, Policy), (
        f"{type(policy).__name__} lacks a member of the Policy protocol "
        "(arms, select, update, propensities)"
    )
    arms = policy.arms
    assert isinstance(arms, tuple) and arms, f"arms must be a non-empty tuple, got {arms!r}"
    assert len(set(s.names)) == len(s.names), f"arm names repeat: {s.names}"
    assert all(isinstance(n, str) for n in s.names), "every arm has a str name"


def _selections_within(s: _Subject) -> None:
    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds(), as_arms=st.booleans())
    def law(seed: int, rounds: list[tuple[Any, Any, Any]], as_arms: bool) -> None:
        policy = s.build(seed)
        by_name = {a.name: a for a in policy.arms}
        for i, (context, allowed, reward) in enumerate(rounds):
            passed = allowed
            if as_arms and allowed is not None:  # Arms and names are both accepted
                passed = [by_name[n] for n in allowed]
            arm = policy.select(context, allowed=passed)
            assert arm in policy.arms, f"select returned {arm!r}, not one of the arms"
            if allowed is not None:
                assert arm.name in allowed, f"select returned {arm.name} outside {allowed}"
            if reward is not NO_REWARD:
                policy.update(arm, reward, context=context, timestamp=_T0 + i)

    law()


def _same_seed(s: _Subject) -> None:
    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds())
    def law(seed: int, rounds: list[tuple[Any, Any, Any]]) -> None:
        first, second = s.build(seed), s.build(seed)
        assert play(first, rounds) == play(second, rounds), "one seed gave two sequences"
        assert first.propensities() == second.propensities(), "one seed, two propensities"

    law()


def _bad_calls(s: _Subject) -> st.SearchStrategy[tuple[str, Any, type[Exception]]]:
    """(what, call, the error it must raise)."""
    known = set(s.names)
    arm = st.sampled_from(s.names)
    foreign = sbst.arm_names().filter(lambda n: n not in known)
    return st.one_of(
        st.tuples(st.just("update"), st.tuples(arm, sbst.bad_rewards), st.just(InvalidRewardError)),
        st.tuples(
            st.just("update"),
            st.tuples(st.one_of(foreign, st.just(3), st.just(None)), st.just(1.0)),
            st.just(UnknownArmError),
        ),
        st.tuples(
            st.just("update-timestamp"),
            st.tuples(arm, st.sampled_from([datetime(2026, 1, 1), "noon", float("nan")])),
            st.just(InvalidArgumentError),
        ),
        st.tuples(
            st.just("select-context"),
            st.sampled_from([["crowd"], "crowd", 3]),
            st.just(InvalidArgumentError),
        ),
        st.tuples(
            st.just("allowed"),
            st.sampled_from([[], set(), "SC", 3]),
            st.just(InvalidArgumentError),
        ),
        st.tuples(st.just("allowed"), foreign.map(lambda n: [n]), st.just(UnknownArmError)),
    )


def _refused_calls(s: _Subject) -> None:
    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds(max_size=12), bad=_bad_calls(s))
    def law(
        seed: int, rounds: list[tuple[Any, Any, Any]], bad: tuple[str, Any, type[Exception]]
    ) -> None:
        kind, argument, error = bad
        policy, twin = s.build(seed), s.build(seed)
        play(policy, rounds)
        play(twin, rounds)
        calls: list[Callable[[], object]]
        if kind == "update":
            calls = [lambda: policy.update(argument[0], argument[1], timestamp=_T0 - 1)]
        elif kind == "update-timestamp":
            calls = [lambda: policy.update(argument[0], 1.0, timestamp=argument[1])]
        elif kind == "select-context":
            calls = [lambda: policy.select(argument), lambda: policy.propensities(argument)]
        else:
            calls = [
                lambda: policy.select(allowed=argument),
                lambda: policy.propensities(allowed=argument),
            ]
        for call in calls:
            try:
                call()
            except error as exc:
                assert str(exc), f"{type(exc).__name__} without a message"
            except Exception as exc:
                raise AssertionError(
                    f"{kind} {argument!r} raised {type(exc).__name__}, not {error.__name__}"
                ) from exc
            else:
                raise AssertionError(f"{kind} {argument!r} was accepted")
        _same_state(s, policy, twin, seed, f"the refused {kind} {argument!r}")

    law()


def _by_name(s: _Subject) -> None:
    @s.given(
        seed=st.integers(0, 2**16),
        rounds=s.rounds(max_size=12),
        index=st.integers(0, len(s.names) - 1),
        reward=sbst.rewards,
    )
    def law(seed: int, rounds: list[tuple[Any, Any, Any]], index: int, reward: float) -> None:
        by_arm, by_name = s.build(seed), s.build(seed)
        play(by_arm, rounds)
        play(by_name, rounds)
        by_arm.update(by_arm.arms[index], reward, timestamp=_T0 + 999)
        by_name.update(s.names[index], reward, timestamp=_T0 + 999)
        _same_state(s, by_name, by_arm, seed, "updating by name instead of by arm")

    law()


def _distribution(s: _Subject) -> None:
    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds(), allowed=s.allowed(), ctx=s.contexts)
    def law(seed: int, rounds: list[tuple[Any, Any, Any]], allowed: Any, ctx: Any) -> None:
        policy = s.build(seed)
        play(policy, rounds)
        shares = policy.propensities(ctx, allowed=allowed)
        assert isinstance(shares, dict), f"propensities returned a {type(shares).__name__}"
        names = [a.name for a in policy.arms]
        assert sorted(shares) == sorted(names), f"keyed {sorted(shares)}, not by arm name"
        for name, share in shares.items():
            assert isinstance(share, float) and 0.0 <= share <= 1.0, f"{name}: {share!r}"
            if allowed is not None and name not in allowed:
                assert share == 0.0, f"{name} is not allowed but has propensity {share}"
        total = math.fsum(shares.values())
        assert math.isclose(total, 1.0, abs_tol=1e-9), f"propensities sum to {total}"
        assert policy.propensities(ctx, allowed=allowed) == shares, "propensities changed"

    law()


def _frequencies(s: _Subject) -> None:
    # Statistical, so a fixed seeded experiment rather than a search: after the
    # same updates (no selections, so no seed-dependent state), the first
    # selection of many differently seeded policies falls on each arm as often
    # as the policies' propensities say on average.
    draws = 800
    schedule_rng = np.random.default_rng(2024)
    subsets: list[list[str] | None] = [None, s.names[: max(1, len(s.names) // 2)]]
    for updates in (0, 12, 40):
        schedule = [
            (s.names[int(schedule_rng.integers(len(s.names)))], float(schedule_rng.random() < 0.6))
            for _ in range(updates)
        ]
        for allowed in subsets:
            expected: Counter[str] = Counter()
            seen: Counter[str] = Counter()
            for seed in range(draws):
                policy = s.build(seed)
                for i, (name, reward) in enumerate(schedule):
                    policy.update(name, reward, timestamp=_T0 + i)
                for name, share in policy.propensities(allowed=allowed).items():
                    expected[name] += share / draws
                seen[policy.select(allowed=allowed).name] += 1
            for name in s.names:
                share = expected[name]
                error = math.sqrt(max(share * (1 - share), 1e-4) / draws)
                assert abs(seen[name] / draws - share) < 6 * error + 1e-9, (
                    f"after {updates} updates, allowed={allowed}: {name} was chosen "
                    f"{seen[name]} times in {draws}, its propensity says {share:.3f}"
                )


def _persistent(s: _Subject) -> Any:
    if not s.tags.stored_form:
        raise Skip("declares no stored form (PolicyTags.stored_form is False)")
    return type(s.sample)


def _check_persistent(s: _Subject) -> Any:
    """The class, once the policy is seen to have the stored form its tags declare."""
    cls = _persistent(s)
    assert isinstance(s.sample, PersistentPolicy), (
        f"{cls.__name__} declares a stored form but is not a PersistentPolicy "
        "(name, config, to_dict, add_arm, remove_arm)"
    )
    assert callable(getattr(cls, "from_dict", None)), (
        f"{cls.__name__} declares a stored form but has no from_dict classmethod"
    )
    return cls


def _round_trip(s: _Subject) -> None:
    cls = _check_persistent(s)

    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds(), future=s.rounds())
    def law(seed: int, rounds: list[tuple[Any, Any, Any]], future: Any) -> None:
        policy = s.build(seed)
        play(policy, rounds)
        stored = json.loads(json.dumps(policy.to_dict()))
        clone = cls.from_dict(stored)
        assert _fingerprint(clone) == _fingerprint(policy), "from_dict(to_dict()) differs"
        assert play(clone, future, 500) == play(policy, future, 500), (
            "the restored policy chose differently"
        )
        assert _fingerprint(clone) == _fingerprint(policy), "the restored policy learnt otherwise"

    law()


def _copies(s: _Subject) -> None:
    @s.given(seed=st.integers(0, 2**16), rounds=s.rounds(), future=s.rounds())
    def law(seed: int, rounds: list[tuple[Any, Any, Any]], future: Any) -> None:
        policy = s.build(seed)
        play(policy, rounds)
        clones = [pickle.loads(pickle.dumps(policy)), copy.deepcopy(policy)]
        chosen = play(policy, future, 500)
        for clone, how in zip(clones, ("pickled", "deep-copied"), strict=True):
            assert play(clone, future, 500) == chosen, f"the {how} policy chose differently"

    law()


def _arms_change(s: _Subject) -> None:
    _check_persistent(s)
    known = set(s.names)

    @s.given(
        seed=st.integers(0, 2**16),
        rounds=s.rounds(max_size=12),
        newcomer=sbst.arm_names().filter(lambda n: n not in known),
        gone=st.sampled_from(s.names),
    )
    def law(seed: int, rounds: Any, newcomer: str, gone: str) -> None:
        policy = s.build(seed)
        play(policy, rounds)
        policy.add_arm(NamedArm(newcomer))
        assert policy.arms[-1] == NamedArm(newcomer), "an added arm is the last arm"
        assert newcomer in policy.propensities(), "an added arm has a propensity"
        assert policy.select(allowed=[newcomer]).name == newcomer
        policy.update(newcomer, 1.0, timestamp=_T0 + 100)
        before = _fingerprint(policy)
        for bad, error in ((NamedArm(s.names[0]), InvalidArgumentError),):
            try:
                policy.add_arm(bad)
            except error:
                pass
            else:
                raise AssertionError(f"adding a second arm named {bad.name!r} was accepted")
        assert _fingerprint(policy) == before, "a refused add_arm changed the policy"
        policy.remove_arm(gone)
        names = [a.name for a in policy.arms]
        assert gone not in names and gone not in policy.propensities(), "a removed arm remains"
        assert gone not in play(policy, [(None, None, 1.0)] * 20, 200), "a removed arm was chosen"
        before = _fingerprint(policy)
        try:
            policy.remove_arm(gone)
        except UnknownArmError:
            pass
        else:
            raise AssertionError(f"removing {gone!r} twice was accepted")
        assert _fingerprint(policy) == before, "a refused remove_arm changed the policy"
        for name in names[1:]:
            policy.remove_arm(name)
        try:
            policy.remove_arm(names[0])
        except InvalidArgumentError:
            pass
        else:
            raise AssertionError("removing the last arm was accepted")
        assert [a.name for a in policy.arms] == names[:1]

    law()


def _beta_rule(s: _Subject) -> dict[str, Any]:
    """The Beta update the policy (or the one it wraps) declares: its tags, then config()."""
    inner = _innermost(s.sample)
    if not _declared_tags(inner).beta_update:
        raise Skip("declares no Beta update rule (PolicyTags.beta_update is False)")
    assert isinstance(s.sample, BayesianPolicy), (
        f"{type(s.sample).__name__} declares a Beta update but is not a BayesianPolicy "
        "(posterior, posteriors)"
    )
    rule = _update_rule(s.sample)
    assert rule is not None, (
        f"{type(inner).__name__} declares a Beta update but its config() states no 'forgetting'"
    )
    return rule


def _bayesian_rule(s: _Subject, *, forgetting: bool) -> dict[str, Any]:
    rule = _beta_rule(s)
    if rule["half_life"] is not None:
        raise Skip("forgets by wall-clock time (see the half-life law)")
    if forgetting != (rule["forgetting"] < 1.0):
        raise Skip(f"declares forgetting={rule['forgetting']}")
    return rule


def _posteriors_before_after(
    s: _Subject, seed: int, rounds: Any, index: int, reward: float
) -> tuple[Any, dict[str, Any], dict[str, Any], str]:
    policy = s.build(seed)
    play(policy, rounds)
    before = policy.posteriors()
    name = s.names[index]
    assert sorted(before) == sorted(s.names), "posteriors() is keyed by arm name"
    for arm in policy.arms:
        assert policy.posterior(arm) == before[arm.name] == policy.posterior(arm.name)
    policy.update(name, reward, timestamp=_T0 + 999)
    return policy, before, policy.posteriors(), name


def _conjugate(s: _Subject) -> None:
    _bayesian_rule(s, forgetting=False)

    @s.given(
        seed=st.integers(0, 2**16),
        rounds=s.rounds(),
        index=st.integers(0, len(s.names) - 1),
        reward=sbst.rewards,
    )
    def law(seed: int, rounds: Any, index: int, reward: float) -> None:
        _, before, after, name = _posteriors_before_after(s, seed, rounds, index, reward)
        a, b = before[name].alpha, before[name].beta
        assert _close(after[name].alpha, a + reward) and _close(after[name].beta, b + 1 - reward), (
            f"Beta({a}, {b}) updated with {reward} became {after[name]}, "
            f"not Beta({a + reward}, {b + 1 - reward})"
        )
        for other in s.names:
            if other != name:
                assert after[other] == before[other], f"updating {name} changed {other}"

    law()


def _forgetting_rule(s: _Subject) -> dict[str, Any]:
    rule = _bayesian_rule(s, forgetting=True)
    if rule["discount"] == "all" and not callable(rule["prior"]):
        raise Skip("discounts every arm toward a prior it does not expose (no prior(arm))")
    return rule


def _forgetting(s: _Subject) -> None:
    rule = _forgetting_rule(s)
    lam, discount, prior = rule["forgetting"], rule["discount"], rule["prior"]

    @s.given(
        seed=st.integers(0, 2**16),
        rounds=s.rounds(),
        index=st.integers(0, len(s.names) - 1),
        reward=sbst.rewards,
    )
    def law(seed: int, rounds: Any, index: int, reward: float) -> None:
        policy, before, after, name = _posteriors_before_after(s, seed, rounds, index, reward)
        for arm in s.names:
            a, b = before[arm].alpha, before[arm].beta
            if discount == "all":
                a0, b0 = prior(arm).alpha, prior(arm).beta
                a, b = a0 + lam * (a - a0), b0 + lam * (b - b0)
            elif arm == name:
                a, b = lam * a, lam * b
            if arm == name:
                a, b = a + reward, b + 1 - reward
            got = after[arm]
            assert _close(got.alpha, a) and _close(got.beta, b), (
                f"with forgetting={lam} (discount={discount!r}), {arm} became {got} after "
                f"updating {name} with {reward}, not Beta({a}, {b})"
            )

    law()


def _half_life_rule(s: _Subject) -> dict[str, Any]:
    rule = _beta_rule(s)
    if rule["half_life"] is None:
        raise Skip("declares no half_life")
    if not callable(rule["prior"]):
        raise Skip("forgets toward a prior it does not expose (no prior(arm))")
    return rule


def _half_life(s: _Subject) -> None:
    rule = _half_life_rule(s)
    half_life, prior = float(rule["half_life"]), rule["prior"]
    keep = 0.5 * (rule["forgetting"] if rule["discount"] == "all" else 1.0)

    @s.given(
        seed=st.integers(0, 2**16),
        first=st.integers(0, len(s.names) - 1),
        second=st.integers(0, len(s.names) - 1),
        reward=sbst.rewards,
    )
    def law(seed: int, first: int, second: int, reward: float) -> None:
        policy = s.build(seed)
        policy.update(s.names[first], 1.0, timestamp=_T0)
        before = policy.posteriors()
        policy.update(s.names[second], reward, timestamp=_T0 + half_life)
        after = policy.posteriors()
        for arm in s.names:
            if arm == s.names[second]:
                continue
            a0, b0 = prior(arm).alpha, prior(arm).beta
            a, b = a0 + keep * (before[arm].alpha - a0), b0 + keep * (before[arm].beta - b0)
            assert _close(after[arm].alpha, a) and _close(after[arm].beta, b), (
                f"one half-life ({half_life} s) later {arm} is {after[arm]}, not Beta({a}, {b})"
            )

    law()


_LAWS: dict[str, Callable[[_Subject], None]] = {
    "is a policy": _is_a_policy,
    "selections are arms of the policy and of allowed": _selections_within,
    "same seed, same sequence": _same_seed,
    "refused calls change nothing": _refused_calls,
    "update by name equals update by arm": _by_name,
    "propensities are a distribution over the arms": _distribution,
    "propensities match selection frequencies": _frequencies,
    "to_dict/from_dict continues exactly": _round_trip,
    "pickle and deepcopy continue exactly": _copies,
    "arms can be added and removed": _arms_change,
    "conjugate update": _conjugate,
    "forgetting update": _forgetting,
    "half-life forgetting": _half_life,
}
assert tuple(_LAWS) == POLICY_LAWS

#: What decides whether a law applies (raising Skip when it does not), for the laws
#: that apply to some policies only: the tags the class declares, then its config().
_APPLIES: dict[str, Callable[[_Subject], object]] = {
    "to_dict/from_dict continues exactly": _persistent,
    "arms can be added and removed": _persistent,
    "conjugate update": lambda s: _bayesian_rule(s, forgetting=False),
    "forgetting update": _forgetting_rule,
    "half-life forgetting": _half_life_rule,
}


def _slug(law: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", law.lower()).strip("-")


@attrs.frozen(eq=False)
class PolicyLaw:
    """One law of :data:`POLICY_LAWS` bound to the policies one factory builds.

    Call it to check the law: it returns the :class:`~speechbandit.testing.LawResult`
    when the law holds, raises :class:`~speechbandit.testing.ConformanceError` when
    it is broken, and, when the law does not apply, skips the pytest test it runs
    in (``pytest.skip``), or outside pytest returns the skipped result.
    :meth:`run` only reports.

    Attributes
    ----------
    law : str
        The law's name.
    subject : str
        The policy's class name (its label when the factories were named).
    id : str
        ``"subject-law-in-kebab-case"``, the pytest id.
    """

    law: str
    subject: str
    _lazy: _LazySubject = attrs.field(repr=False)

    @property
    def id(self) -> str:
        """The pytest id: the subject and the law, kebab-case."""
        return f"{self.subject}-{_slug(self.law)}"

    def skip_reason(self) -> str | None:
        """Why the law does not apply to the policy (from its declared tags), or None."""
        applies = _APPLIES.get(self.law)
        if applies is None:
            return None
        try:
            applies(self._lazy.get())
        except Skip as exc:
            return str(exc)
        except Exception:  # the law applies, and running it will say what is wrong
            return None
        return None

    def run(self) -> LawResult:
        """Check the law and report: passed, failed (with the story) or skipped."""
        subject = self._lazy.get()
        return run_law(self.law, lambda: _LAWS[self.law](subject))

    def __call__(self) -> LawResult:
        result = self.run()
        if result.outcome == "failed":
            raise ConformanceError(ConformanceReport(self.subject, (result,)))
        if result.outcome == "skipped" and "pytest" in sys.modules:
            import pytest

            pytest.skip(f"{self.law}: {result.detail}")
        return result

    def __repr__(self) -> str:
        return f"PolicyLaw({self.id})"


class _LazySubject:
    """The :class:`_Subject` of a factory, built the first time a law needs it."""

    def __init__(
        self,
        factory: SeededFactory,
        contexts: st.SearchStrategy[Any] | None,
        settings: Settings | None,
    ) -> None:
        self._args = (factory, contexts, settings)
        self._subject: _Subject | None = None

    def get(self) -> _Subject:
        if self._subject is None:
            factory, contexts, settings = self._args
            self._subject = _Subject(factory, contexts, settings or _default_settings())
        return self._subject


def _chosen(laws: Iterable[str] | None) -> tuple[str, ...]:
    chosen = POLICY_LAWS if laws is None else tuple(laws)
    unknown = [law for law in chosen if law not in _LAWS]
    if unknown:
        raise InvalidArgumentError(f"unknown laws {unknown}; the laws are {list(POLICY_LAWS)}")
    return chosen


def yield_laws(
    factory: SeededFactory,
    *,
    laws: Iterable[str] | None = None,
    contexts: st.SearchStrategy[Any] | None = None,
    settings: Settings | None = None,
    subject: str | None = None,
) -> Iterator[PolicyLaw]:
    """One :class:`PolicyLaw` per law, for the policies ``factory(seed=...)`` builds.

    For test runners other than pytest (or to pick laws by hand): call each
    one, or its :meth:`~PolicyLaw.run`. The arguments are
    :func:`check_policy`'s; ``subject`` labels the laws (by default the class
    name of ``factory(seed=0)``).

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, Uniform
    >>> from speechbandit.testing import yield_laws
    >>> laws = list(yield_laws(lambda seed: Uniform(SPEECH_ARMS, seed=seed)))
    >>> laws[0].id
    'Uniform-is-a-policy'
    >>> laws[0].run().outcome, laws[-1].skip_reason()
    ('passed', 'declares no Beta update rule (PolicyTags.beta_update is False)')
    """
    chosen = _chosen(laws)
    lazy = _LazySubject(factory, contexts, settings)
    label = subject if subject is not None else type(lazy.get().sample).__name__
    for law in chosen:
        yield PolicyLaw(law, label, lazy)


def parametrize_with_laws(
    factories: SeededFactory | Iterable[SeededFactory] | Mapping[str, SeededFactory],
    *,
    laws: Iterable[str] | None = None,
    contexts: st.SearchStrategy[Any] | None = None,
    settings: Settings | None = None,
) -> Any:
    """A pytest decorator: one test item per (policy, law), the test taking ``law``.

    Like scikit-learn's ``parametrize_with_checks``: each law is its own test
    (so a failure names it, ``-k`` selects it and ``pytest -n`` spreads the
    laws over workers). A law that does not apply (by the policy's declared
    :class:`PolicyTags`) is skipped with the reason.

    Parameters
    ----------
    factories : callable, iterable of callables, or mapping of label to callable
        ``factory(seed=n)`` builds a fresh policy; a mapping's keys label the
        items (by default the policy's class name, numbered when repeated).
    laws, contexts, settings
        As for :func:`check_policy`.

    Examples
    --------
    ::

        from speechbandit.testing import parametrize_with_laws

        @parametrize_with_laws(lambda seed: EpsilonGreedy(SPEECH_ARMS, seed=seed))
        def test_epsilon_greedy(law):
            law()
    """
    import pytest

    if callable(factories):
        named: list[tuple[str | None, SeededFactory]] = [(None, factories)]
    elif isinstance(factories, Mapping):
        named = [(str(label), factory) for label, factory in factories.items()]
    else:
        named = [(None, factory) for factory in factories]
    items: list[PolicyLaw] = []
    seen: Counter[str] = Counter()
    for label, factory in named:
        if label is None:
            label = type(factory(seed=0)).__name__
            seen[label] += 1
            if seen[label] > 1:
                label = f"{label}{seen[label] - 1}"
        items += yield_laws(factory, laws=laws, contexts=contexts, settings=settings, subject=label)
    return pytest.mark.parametrize("law", items, ids=[item.id for item in items])


def check_policy(
    factory: SeededFactory,
    *,
    laws: Iterable[str] | None = None,
    contexts: st.SearchStrategy[Any] | None = None,
    settings: Settings | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Run the policy laws against the policies ``factory(seed=...)`` builds.

    Parameters
    ----------
    factory : callable
        ``factory(seed=n)`` returns a new policy seeded with ``n``; two calls
        with one seed must build the same policy.
    laws : iterable of str, optional
        Run only these laws (names from :data:`POLICY_LAWS`); by default all.
        A law that does not apply (``to_dict`` on a policy that is not a
        :class:`~speechbandit.PersistentPolicy`, say) is reported as skipped.
    contexts : hypothesis strategy, optional
        The contexts to decide in. By default drawn from the policy's
        ``context_spec`` (or ``spec``) when it has one, else a few mappings a
        policy without contexts must accept and ignore.
    settings : hypothesis.settings, optional
        Default: 25 derandomized examples per law, no deadline, no database.
    raise_on_failure : bool
        Raise :class:`~speechbandit.testing.ConformanceError` when a law fails
        (the default), rather than only reporting it.

    Returns
    -------
    ConformanceReport
        One :class:`~speechbandit.testing.LawResult` per law.

    Notes
    -----
    Which laws apply is declared by the policy's class, as
    :class:`PolicyTags` (``__policy_tags__``): the stored-form laws need
    ``stored_form``; the conjugate, forgetting and half-life laws need
    ``beta_update`` (on the policy, or for a wrapper on its innermost
    ``.policy``), and then read the rule's ``"forgetting"``, ``"discount"``
    (``"played"`` or ``"all"``) and ``"half_life"`` from its ``config()``, as
    :class:`~speechbandit.ThompsonSampling` declares them. A class that
    declares no tags gets those its protocols imply (:func:`policy_tags`).

    Examples
    --------
    >>> from speechbandit import SPEECH_ARMS, Uniform
    >>> from speechbandit.testing import check_policy
    >>> report = check_policy(lambda seed: Uniform(SPEECH_ARMS, seed=seed),
    ...                       laws=["is a policy", "same seed, same sequence"])
    >>> print(report)
    Uniform: 2 passed, 0 failed, 0 skipped
      passed   is a policy
      passed   same seed, same sequence
    """
    chosen = _chosen(laws)
    lazy = _LazySubject(factory, contexts, settings)
    subject = type(lazy.get().sample).__name__
    results = tuple(PolicyLaw(law, subject, lazy).run() for law in chosen)
    report = ConformanceReport(subject, results)
    if raise_on_failure and not report.ok:
        raise ConformanceError(report)
    return report
