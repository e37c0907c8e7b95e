"""The simulation runner: exact bookkeeping, reproducibility, workers, and the vectorized
policies against the one-at-a-time core policies."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from speechbandit import (
    KLUCB,
    SPEECH_ARMS,
    UCB1,
    Arm,
    InvalidArgumentError,
    NamedArm,
    ThompsonSampling,
    Uniform,
)
from speechbandit.sim import (
    BernoulliEnvironment,
    ContextualEnvironment,
    DriftingEnvironment,
    SimulationResult,
    paper_environment,
    simulate,
)

from .strategies import rate_maps

ENV = paper_environment("R_u", "uniform")


def thompson_factory(arms: Sequence[Arm], seed: int) -> ThompsonSampling:
    """One-at-a-time Thompson sampling through the public API (module level: picklable)."""
    return ThompsonSampling(arms, seed=seed)


class FixedArm:
    """A minimal Policy-protocol object (not persistent) that always plays one arm."""

    def __init__(self, arms: Sequence[Arm], choice: str) -> None:
        self._arms = tuple(arms)
        self._choice = next(a for a in arms if a.name == choice)
        self.contexts: list[Any] = []
        self.rewards: list[tuple[str, float]] = []

    @property
    def arms(self) -> tuple[Arm, ...]:
        return self._arms

    def select(self, context: Any = None, *, allowed: Iterable[Arm | str] | None = None) -> Arm:
        self.contexts.append(context)
        return self._choice

    def update(self, arm: Arm | str, reward: float) -> None:
        self.rewards.append((arm if isinstance(arm, str) else arm.name, reward))

    def propensities(
        self, context: Any = None, *, allowed: Iterable[Arm | str] | None = None
    ) -> dict[Arm, float]:
        return {a: float(a == self._choice) for a in self._arms}


def _arrays(result: SimulationResult) -> list[np.ndarray]:
    arrays = [result.chosen, result.rewards, result.observed, result.regret]
    if result.alpha is not None and result.beta is not None:
        arrays += [result.alpha, result.beta]
    return arrays


@pytest.mark.parametrize("policy", ["thompson", "ucb1", "klucb", "uniform", thompson_factory])
def test_cold_start_plays_every_arm_n_times_first(policy: Any) -> None:
    """The first K x n decisions of every replication play each arm exactly n times."""
    result = simulate(policy, ENV, rounds=20, pulls_per_arm=3, replications=40, seed=2)
    first = result.chosen[:, :18]
    for i in range(len(ENV.arms)):
        assert (first == i).sum(axis=1).tolist() == [3] * 40
    assert result.chosen.shape == (40, 38)
    assert result.counts.sum(axis=1).tolist() == [38] * 40


def test_cold_start_order_is_uniformly_random() -> None:
    """Which arm opens the cold start is uniform over the arms (ColdStart's distribution)."""
    result = simulate("uniform", ENV, rounds=0, pulls_per_arm=2, replications=3000, seed=5)
    opening = np.bincount(result.chosen[:, 0], minlength=6)
    assert stats.chisquare(opening).pvalue > 0.001


@pytest.mark.parametrize("policy", ["thompson", "ucb1", "uniform"])
def test_same_seed_same_result_other_seed_differs(policy: str) -> None:
    """A seed reproduces every array; another seed does not."""
    one = simulate(policy, ENV, rounds=60, replications=30, seed=11)
    two = simulate(policy, ENV, rounds=60, replications=30, seed=11)
    other = simulate(policy, ENV, rounds=60, replications=30, seed=12)
    for a, b in zip(_arrays(one), _arrays(two), strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(one.chosen, other.chosen)


def test_workers_do_not_change_the_result() -> None:
    """workers=1 and workers=2 give identical arrays (vectorized and factory paths)."""
    for policy, replications in (("thompson", 130), (thompson_factory, 9)):
        options: dict[str, Any] = {"rounds": 40, "replications": replications, "seed": 3}
        options["chunk_size"] = 40 if policy == "thompson" else 4
        alone = simulate(policy, ENV, workers=1, **options)
        pooled = simulate(policy, ENV, workers=2, **options)
        for a, b in zip(_arrays(alone), _arrays(pooled), strict=True):
            np.testing.assert_array_equal(a, b)
        assert pooled.seconds > 0 and pooled.decisions_per_second > 0


def test_chunk_size_changes_streams_not_shapes() -> None:
    """Chunks draw their own streams: a different chunk_size is a different (valid) run."""
    a = simulate("thompson", ENV, rounds=30, replications=50, seed=1, chunk_size=50)
    b = simulate("thompson", ENV, rounds=30, replications=50, seed=1, chunk_size=7)
    assert a.chosen.shape == b.chosen.shape
    assert not np.array_equal(a.chosen, b.chosen)


@pytest.mark.parametrize("path", ["thompson", thompson_factory])
@pytest.mark.parametrize(("delay", "missing"), [(0, 0.0), (7, 0.0), (0, 0.4), (5, 0.3)])
def test_posteriors_count_exactly_the_rewards_that_arrived(
    path: Any, delay: int, missing: float
) -> None:
    """alpha - 1 and beta - 1 count the observed rewards that arrived before the run ended."""
    result = simulate(
        path, ENV, rounds=50, replications=25, seed=4, delay=delay, missing=missing, chunk_size=10
    )
    assert result.alpha is not None and result.beta is not None
    arrived = result.observed.copy()
    if delay:
        arrived[:, result.total_rounds - delay :] = False
    for r in range(result.replications):
        for i in range(6):
            mask = arrived[r] & (result.chosen[r] == i)
            wins = int(result.rewards[r][mask].sum())
            assert result.alpha[r, i] == 1 + wins
            assert result.beta[r, i] == 1 + int(mask.sum()) - wins
    if missing:
        assert 0.2 < 1 - result.observed.mean() < 0.5
    else:
        assert result.observed.all()


@pytest.mark.parametrize(
    "options",
    [
        {"forgetting": 0.9},
        {"forgetting": 0.8, "discount": "all", "prior": (2.0, 3.0)},
        {"prior": (0.5, 4.0)},
    ],
)
def test_vectorized_updates_equal_the_core_rule(options: dict[str, Any]) -> None:
    """Replaying a vectorized run's history into ThompsonSampling gives its final posteriors."""
    result = simulate("thompson", ENV, rounds=80, replications=6, seed=9, delay=2, **options)
    assert result.alpha is not None and result.beta is not None
    for r in range(result.replications):
        core = ThompsonSampling(ENV.arms, **options)
        for t in range(result.total_rounds - 2):
            core.update(ENV.arms[result.chosen[r, t]], float(result.rewards[r, t]))
        for i, arm in enumerate(ENV.arms):
            assert result.alpha[r, i] == pytest.approx(core.posterior(arm).alpha, rel=1e-12)
            assert result.beta[r, i] == pytest.approx(core.posterior(arm).beta, rel=1e-12)


@pytest.mark.parametrize(("name", "cls"), [("ucb1", UCB1), ("klucb", KLUCB)])
def test_vectorized_index_choices_are_the_core_leaders(name: str, cls: type) -> None:
    """Every vectorized UCB1/KL-UCB choice is a leader of the core policy fed the same history."""
    result = simulate(name, ENV, rounds=40, pulls_per_arm=1, replications=4, seed=6, delay=1)
    cold = len(ENV.arms)
    for r in range(result.replications):
        core = cls(ENV.arms, seed=0)
        for t in range(result.total_rounds):
            arm = ENV.arms[result.chosen[r, t]]
            if t >= cold:
                assert core.propensities()[arm.name] > 0, (r, t)
            if t >= 1:  # delay 1: the previous round's reward arrives now
                core.update(ENV.arms[result.chosen[r, t - 1]], float(result.rewards[r, t - 1]))


def test_index_policies_break_ties_at_random() -> None:
    """Arms with equal indices are chosen evenly, not always the first."""
    env = BernoulliEnvironment({"a": 1.0, "b": 1.0, "c": 1.0})
    result = simulate("ucb1", env, rounds=1, pulls_per_arm=1, replications=3000, seed=8)
    last = np.bincount(result.chosen[:, -1], minlength=3)
    assert stats.chisquare(last).pvalue > 0.001


def _homogeneity_pvalue(a: np.ndarray, b: np.ndarray, categories: int) -> float:
    table = np.array([np.bincount(a, minlength=categories), np.bincount(b, minlength=categories)])
    table = table[:, table.sum(axis=0) > 0]
    return float(stats.chi2_contingency(table).pvalue)


def _count_bins(a: np.ndarray, b: np.ndarray, bins: int = 5) -> tuple[np.ndarray, np.ndarray]:
    edges = np.unique(np.quantile(np.concatenate([a, b]), np.linspace(0, 1, bins + 1)[1:-1]))
    return np.searchsorted(edges, a, side="right"), np.searchsorted(edges, b, side="right")


def _same_distribution(vectorized: SimulationResult, reference: SimulationResult) -> list[float]:
    """p-values: most-played arm, and each arm's final count in pooled-quantile bins."""
    pvalues = [
        _homogeneity_pvalue(
            vectorized.counts.argmax(axis=1), reference.counts.argmax(axis=1), len(ENV.arms)
        )
    ]
    for i in range(len(ENV.arms)):
        a, b = _count_bins(vectorized.counts[:, i], reference.counts[:, i])
        pvalues.append(_homogeneity_pvalue(a, b, 6))
    return pvalues


def test_vectorized_thompson_matches_one_at_a_time_in_distribution() -> None:
    """Vectorized TS and ThompsonSampling (+ColdStart) agree: chi-square at alpha=0.001, regret."""
    options: dict[str, Any] = {"rounds": 120, "pulls_per_arm": 2, "seed": 2024}
    vectorized = simulate("thompson", ENV, replications=4000, **options)
    reference = simulate(thompson_factory, ENV, replications=1500, **options)
    assert min(_same_distribution(vectorized, reference)) > 0.001
    total_v, total_r = vectorized.regret.sum(axis=1), reference.regret.sum(axis=1)
    standard_error = math.hypot(
        total_v.std() / math.sqrt(total_v.size), total_r.std() / math.sqrt(total_r.size)
    )
    assert abs(total_v.mean() - total_r.mean()) < 4 * standard_error + 0.05 * total_r.mean()
    # The same comparison tells a different policy apart, so it can fail.
    other = simulate("thompson", ENV, replications=4000, prior=(5.0, 5.0), **options)
    assert min(_same_distribution(other, reference)) < 0.001


def test_a_plain_policy_runs_without_cold_start_wrapper() -> None:
    """A Policy that is not persistent gets the runner's cold start and every arrived reward."""
    seen: list[FixedArm] = []

    def factory(arms: Sequence[Arm], seed: int) -> FixedArm:
        policy = FixedArm(arms, "ND")
        seen.append(policy)
        return policy

    result = simulate(factory, ENV, rounds=10, pulls_per_arm=1, replications=3, seed=1, delay=2)
    assert (result.chosen[:, 6:] == 3).all()
    assert result.alpha is None
    for policy, rewards, chosen in zip(seen, result.rewards, result.chosen, strict=True):
        assert policy.contexts == [None] * 10
        expected = [
            (ENV.arms[c].name, float(w)) for c, w in zip(chosen[:14], rewards[:14], strict=True)
        ]
        assert policy.rewards == expected


def test_contexts_reach_policies_and_an_oracle_has_no_regret() -> None:
    """Factory policies get each visitor's context; the per-context best arm has zero regret."""
    env = ContextualEnvironment(
        {"a": 0.0, "b": 0.0},
        {"b:group=single": 2.0, "b:group=group": -1.0},
        mix={"group": {"group": 0.5, "single": 0.5}},
    )

    class Oracle(FixedArm):
        def select(self, context: Any = None, *, allowed: Any = None) -> Arm:
            self.contexts.append(context)
            return self._arms[1] if context["group"] == "single" else self._arms[0]

    made: list[Oracle] = []

    def factory(arms: Sequence[Arm], seed: int) -> Oracle:
        made.append(Oracle(arms, "a"))
        return made[-1]

    oracle = simulate(factory, env, rounds=200, pulls_per_arm=0, replications=5, seed=3)
    assert oracle.regret.max() == 0.0
    groups = [c["group"] for c in made[0].contexts]
    assert set(groups) == {"group", "single"}
    # A context-blind policy pays regret in the contexts where its arm is worse.
    blind = simulate("thompson", env, rounds=200, pulls_per_arm=0, replications=50, seed=3)
    assert blind.mean_regret > 10


def test_drift_regret_is_measured_against_the_current_best() -> None:
    """After an abrupt switch a policy stuck on the old best pays the new gap each round."""
    env = DriftingEnvironment({"a": 0.9, "b": 0.1}, {"a": 0.3, "b": 0.8}, start=50)

    def stuck(arms: Sequence[Arm], seed: int) -> FixedArm:
        return FixedArm(arms, "a")

    result = simulate(stuck, env, rounds=100, pulls_per_arm=0, replications=2, seed=1)
    np.testing.assert_allclose(result.regret[:, :50], 0.0)
    np.testing.assert_allclose(result.regret[:, 50:], 0.5)
    assert result.mean_regret == pytest.approx(25.0)
    assert result.best_arm == "a"  # best on average over the run: 0.6 against 0.45


def test_learning_beats_uniform_and_finds_the_best_arm() -> None:
    """Thompson sampling, UCB1 and KL-UCB have less regret than uniform choice."""
    uniform = simulate("uniform", ENV, replications=300, seed=7)
    for name in ("thompson", "ucb1", "klucb"):
        result = simulate(name, ENV, replications=300, seed=7)
        assert result.mean_regret < 0.7 * uniform.mean_regret
        assert result.most_chosen_arm in {"FC", "FD"}
    assert uniform.chosen_rate["FC"] == pytest.approx(1 / 6, abs=0.01)


def test_a_delay_longer_than_the_run_means_nothing_is_learnt() -> None:
    """With every reward still pending, Thompson sampling keeps its priors and plays uniformly."""
    result = simulate("thompson", ENV, rounds=100, replications=200, seed=1, delay=1000)
    assert result.alpha is not None and (result.alpha == 1).all()
    assert max(result.chosen_rate.values()) < 0.19


def test_progress_is_reported_up_to_one() -> None:
    """The progress callback gets nondecreasing fractions ending at 1."""
    for workers in (1, 2):
        fractions: list[float] = []
        simulate(
            "thompson",
            ENV,
            rounds=50,
            replications=60,
            seed=1,
            chunk_size=20,
            workers=workers,
            progress=fractions.append,
        )
        assert fractions == sorted(fractions)
        assert fractions[-1] == 1.0 and 0.0 <= fractions[0] < 1.0


@pytest.mark.parametrize(
    ("policy", "options", "message"),
    [
        ("greedy", {}, "'policy' must be one of"),
        ("thompson", {"forgetting": 1.5}, "forgetting"),
        ("thompson", {"forgetting": float("nan")}, "forgetting"),
        ("thompson", {"discount": "some"}, "discount"),
        ("thompson", {"half_life": 3.0}, "half_life"),
        ("ucb1", {"forgetting": 0.9}, "forgetting"),
        ("klucb", {"c": -1.0}, "'c' must"),
        ("thompson", {"replications": 0}, "replications"),
        ("thompson", {"rounds": -1}, "rounds"),
        ("thompson", {"rounds": 2.5}, "rounds"),
        ("thompson", {"rounds": 0, "pulls_per_arm": 0}, "at least one decision"),
        ("thompson", {"missing": 1.0}, "missing"),
        ("thompson", {"missing": float("nan")}, "missing"),
        ("thompson", {"delay": -1}, "delay"),
        ("thompson", {"workers": 0}, "workers"),
        ("thompson", {"chunk_size": 0}, "chunk_size"),
        ("thompson", {"seed": -3}, "seed"),
        ("thompson", {"progress": 3}, "progress"),
        (42, {}, "policy must"),
        (thompson_factory, {"forgetting": 0.5}, "factory"),
    ],
)
def test_bad_calls_are_refused_by_name(policy: Any, options: dict[str, Any], message: str) -> None:
    """Every bad argument raises InvalidArgumentError naming the problem."""
    with pytest.raises(InvalidArgumentError, match=message):
        simulate(policy, ENV, **options)


def test_bad_environments_and_factories_are_refused() -> None:
    """Non-environments, non-policies, wrong arms and unpicklable factories with workers fail."""
    with pytest.raises(InvalidArgumentError, match="environment"):
        simulate("thompson", {"SC": 0.5})  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match="must return a Policy"):
        simulate(lambda arms, seed: object(), ENV, replications=1)  # type: ignore[arg-type,return-value]
    with pytest.raises(InvalidArgumentError, match="environment's arms"):
        simulate(lambda arms, seed: Uniform([NamedArm("x")]), ENV, replications=1)
    with pytest.raises(InvalidArgumentError, match="picklable"):
        simulate(lambda arms, seed: Uniform(arms), ENV, replications=4, chunk_size=2, workers=2)
    with pytest.raises(InvalidArgumentError, match="not one of its arms"):
        simulate(
            lambda arms, seed: FixedArm([*arms[:-1], NamedArm("FD")], "FD"),
            ENV,
            replications=1,
            pulls_per_arm=0,
        )
    assert SPEECH_ARMS[0] in ENV.arms


def test_an_unseeded_run_records_a_seed_that_reproduces_it() -> None:
    """seed=None draws fresh entropy; the result's seed reruns the same study."""
    first = simulate("thompson", ENV, rounds=20, replications=10)
    again = simulate("thompson", ENV, rounds=20, replications=10, seed=first.seed)
    np.testing.assert_array_equal(first.chosen, again.chosen)
    spawned = np.random.SeedSequence(5).spawn(1)[0]
    assert simulate("uniform", ENV, rounds=5, replications=2, seed=spawned).seed is None


@settings(max_examples=25)
@given(
    rates=rate_maps(max_size=5),
    policy=st.sampled_from(["thompson", "ucb1", "klucb", "uniform"]),
    rounds=st.integers(0, 25),
    cold_start=st.integers(0, 3),
    replications=st.integers(1, 7),
    delay=st.integers(0, 4),
    missing=st.sampled_from([0.0, 0.5]),
    seed=st.integers(0, 2**32),
)
def test_runs_keep_their_invariants(
    rates: dict[str, float],
    policy: str,
    rounds: int,
    cold_start: int,
    replications: int,
    delay: int,
    missing: float,
    seed: int,
) -> None:
    """Any environment and settings: shapes, cold start, regret >= 0, rewards only 0/1."""
    env = BernoulliEnvironment(rates)
    k = len(env.arms)
    total = k * cold_start + rounds
    if total == 0:
        with pytest.raises(InvalidArgumentError):
            simulate(policy, env, rounds=rounds, pulls_per_arm=cold_start, replications=1)
        return
    result = simulate(
        policy,
        env,
        rounds=rounds,
        pulls_per_arm=cold_start,
        replications=replications,
        seed=seed,
        delay=delay,
        missing=missing,
        chunk_size=3,
    )
    assert result.chosen.shape == (replications, total)
    assert ((result.chosen >= 0) & (result.chosen < k)).all()
    assert set(np.unique(result.rewards).tolist()) <= {0, 1}
    assert (result.regret >= -1e-12).all()
    gaps = env.mean_rates(total).max() - env.mean_rates(total)
    np.testing.assert_allclose(result.regret, gaps[result.chosen])
    cold = result.counts if rounds == 0 else None
    if cold is not None:
        assert (cold == cold_start).all()
    p = env.mean_rates(total)
    certain = (p[result.chosen] == 0.0) | (p[result.chosen] == 1.0)
    assert (result.rewards[certain] == p[result.chosen][certain]).all()


def test_any_environment_protocol_object_runs_but_must_pickle_for_workers() -> None:
    """A user's own environment class works; with several workers it must be picklable."""

    class Alternating:
        """Arm 'a' pays on even rounds, 'b' on odd ones."""

        arms = (NamedArm("a"), NamedArm("b"))

        def draw_contexts(self, rng: Any, replications: int, rounds: int) -> dict[str, Any]:
            return {}

        def probabilities(self, round_index: int, contexts: Any) -> np.ndarray:
            return np.array([1.0, 0.0]) if round_index % 2 == 0 else np.array([0.0, 1.0])

        def context_at(self, contexts: Any, replication: int, round_index: int) -> dict[str, Any]:
            return {}

        def mean_rates(self, rounds: int) -> np.ndarray:
            return np.array([0.5, 0.5])

    result = simulate("uniform", Alternating(), rounds=40, pulls_per_arm=0, replications=5, seed=1)
    # Each decision earns exactly when it picks the paying arm, and regrets otherwise.
    np.testing.assert_array_equal(result.rewards, 1 - result.regret)
    with pytest.raises(InvalidArgumentError, match="picklable"):
        simulate("uniform", Alternating(), replications=4, chunk_size=2, workers=2)


def test_cold_start_is_the_deprecated_spelling_of_pulls_per_arm() -> None:
    """simulate(cold_start=) runs the same study as pulls_per_arm=, with a DeprecationWarning."""
    new = simulate("thompson", ENV, rounds=10, pulls_per_arm=2, replications=5, seed=3)
    with pytest.warns(DeprecationWarning, match="pulls_per_arm"):
        old = simulate("thompson", ENV, rounds=10, cold_start=2, replications=5, seed=3)
    np.testing.assert_array_equal(new.chosen, old.chosen)
    assert new.pulls_per_arm == 2
    with pytest.warns(DeprecationWarning, match="pulls_per_arm"):
        assert new.cold_start == 2
    with pytest.raises(InvalidArgumentError, match="not both"):
        simulate("thompson", ENV, pulls_per_arm=2, cold_start=3)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"pulls_per_arm": 2 * 10**18}, "pulls_per_arm"),
        ({"rounds": 10**13}, "rounds"),
        ({"replications": 10**13}, "replications"),
        ({"rounds": 10**9, "replications": 100}, "at most"),
        ({"pulls_per_arm": True}, "pulls_per_arm"),
        ({"robots": 0}, "robots"),
        ({"shared": 1}, "shared"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_counts_are_bounded_before_anything_runs(options: dict[str, Any], message: str) -> None:
    """A count of 2e18 (issue 12) or a run too large to hold is refused at once, by name."""
    with pytest.raises(InvalidArgumentError, match=message):
        simulate("thompson", ENV, **options)


def test_numpy_counts_and_generators_are_accepted() -> None:
    """Any Integral counts (numpy's too) and a Generator as the seed work."""
    result = simulate(
        "thompson",
        ENV,
        rounds=np.int64(5),
        pulls_per_arm=np.int32(1),
        replications=np.uint8(3),
        seed=np.random.default_rng(4),
    )
    assert result.chosen.shape == (3, 11)


def test_every_mapping_about_arms_is_keyed_by_name() -> None:
    """chosen_rate, posteriors, best_arm, the table and the summary all speak arm names."""
    result = simulate("thompson", ENV, rounds=20, replications=4, seed=1)
    names = [arm.name for arm in ENV.arms]
    assert list(result.chosen_rate) == names
    assert list(result.posteriors(0)) == names
    assert result.best_arm in names and result.most_chosen_arm in names
    assert [row.arm for row in result.table()] == names
    summary = result.summary()
    assert list(summary["true_rates"]) == names and list(summary["chosen_rate"]) == names
    assert [row["arm"] for row in summary["table"]] == names


def test_the_policy_label_is_the_kind() -> None:
    """A vectorized run is labelled with the policy's kebab-case kind."""
    for kind in ("thompson", "ucb1", "klucb", "uniform"):
        assert simulate(kind, ENV, rounds=2, replications=1, seed=1).policy == kind
