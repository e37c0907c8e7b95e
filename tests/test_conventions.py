"""docs/conventions.md, checked: every public mapping about arms is keyed the same way."""

from __future__ import annotations

import ast
import functools
import inspect
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import attrs
import pytest

import speechbandit
from speechbandit import (
    SPEECH_ARMS,
    ColdStart,
    Learner,
    StratifiedThompson,
    ThompsonSampling,
    Uniform,
)
from speechbandit.closable import Closable
from speechbandit.sim import paper_environment, simulate

from .public_api import public_modules, public_names

NAMES = [arm.name for arm in SPEECH_ARMS]


def keyed_by_name(mapping: object) -> bool:
    return isinstance(mapping, dict) and list(mapping) == NAMES


def test_every_public_mapping_about_arms_is_keyed_by_arm_name(tmp_path: Path) -> None:
    """Policies, the learner, Decision and SimulationResult all key by the arm's name, in order."""
    thompson = ThompsonSampling(SPEECH_ARMS, seed=1)
    cold = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=1, seed=2)
    stratified = StratifiedThompson(SPEECH_ARMS, by=("crowd",), seed=3)
    for policy in (thompson, cold, Uniform(SPEECH_ARMS, seed=4), stratified):
        assert keyed_by_name(policy.propensities()), type(policy).__name__
    for bayesian in (thompson, cold):
        assert keyed_by_name(bayesian.posteriors())
    assert keyed_by_name(cold.remaining())
    with Learner.open(tmp_path / "ledger.db", ThompsonSampling(SPEECH_ARMS, seed=5)) as learner:
        decision = learner.decide()
        assert keyed_by_name(decision.propensities)
        assert keyed_by_name(decision.posteriors)
        assert keyed_by_name(learner.posteriors())
    result = simulate("thompson", paper_environment("R_u"), rounds=20, replications=3, seed=6)
    assert keyed_by_name(result.posteriors(0))
    assert keyed_by_name(result.chosen_rate)
    assert [row.arm for row in result.table()] == NAMES


def test_arm_objects_are_accepted_wherever_an_arm_is_passed_in() -> None:
    """update, allowed= and lookups take an Arm or its name alike."""
    by_arm, by_name = ThompsonSampling(SPEECH_ARMS, seed=7), ThompsonSampling(SPEECH_ARMS, seed=7)
    by_arm.update(SPEECH_ARMS[3], 1.0, timestamp=1.0)
    by_name.update("ND", 1.0, timestamp=1.0)
    assert by_arm.posteriors() == by_name.posteriors()
    assert by_arm.propensities(allowed=[SPEECH_ARMS[0], SPEECH_ARMS[3]]) == by_name.propensities(
        allowed=["SC", "ND"]
    )
    assert by_arm.posterior(SPEECH_ARMS[3]) == by_name.posterior("ND")


# -- every rule of docs/conventions.md, by introspection over the public API -----------------

PAGE = Path(__file__).parents[1] / "docs" / "conventions.md"
SOURCE = Path(speechbandit.__file__).parent

#: The study wing, where ``condition`` is the study condition (R_u, R_c, R_t or uniform).
STUDY = (
    "speechbandit.analysis",
    "speechbandit.sim",
    "speechbandit.demo",
    "speechbandit.paper",
    "speechbandit.schedule",
)


@functools.cache
def public_callables() -> tuple[tuple[str, Callable[..., Any]], ...]:
    """(dotted name, function) for each public function, class and method, once each."""
    return tuple(_public_callables())


def _public_callables() -> Iterator[tuple[str, Callable[..., Any]]]:
    seen: set[int] = set()
    for module in public_modules():
        for name in public_names(module):
            value = getattr(module, name, None)
            if id(value) in seen or not getattr(value, "__module__", "").startswith("speechbandit"):
                continue
            seen.add(id(value))
            if inspect.isfunction(value):
                yield f"{value.__module__}.{name}", value
            elif inspect.isclass(value) and not issubclass(value, BaseException):
                yield f"{value.__module__}.{name}", value
                for member, attribute in vars(value).items():
                    function = getattr(attribute, "__func__", attribute)
                    if inspect.isfunction(function) and not member.startswith("_"):
                        yield f"{value.__module__}.{name}.{member}", function


def parameters(function: Callable[..., Any]) -> list[inspect.Parameter]:
    try:
        return list(inspect.signature(function).parameters.values())
    except (TypeError, ValueError):
        return []


def is_record(function: Callable[..., Any]) -> bool:
    """An attrs value type: its fields are data (the seed a result was run with), not calls."""
    return inspect.isclass(function) and attrs.has(function)


@pytest.mark.slow  # imports or reads every module of the package
def test_seed_is_keyword_only_everywhere() -> None:
    """Every public call taking a random source takes it as seed=, never positionally."""
    positional = [
        name
        for name, function in public_callables()
        for p in parameters(function)
        if p.name == "seed" and p.kind is not p.KEYWORD_ONLY and not is_record(function)
    ]
    assert not positional, positional


@pytest.mark.slow  # imports or reads every module of the package
def test_the_names_table_holds() -> None:
    """No public parameter uses a name the table lists under "not"."""
    banned = {"reward_name", "decay", "gamma", "features", "ctx"}
    found = [
        f"{name}({p.name}=)"
        for name, function in public_callables()
        for p in parameters(function)
        if p.name in banned
    ]
    assert not found, found
    for word in banned:
        assert f"`{word}`" in PAGE.read_text(encoding="utf-8"), word


@pytest.mark.slow  # imports or reads every module of the package
def test_condition_means_the_study_condition_and_lives_in_the_study_wing() -> None:
    """Outside the analysis and the simulator the learnt reward is `signal`, never `condition`."""
    found = [
        name
        for name, function in public_callables()
        for p in parameters(function)
        if p.name == "condition" and not name.startswith(STUDY) and not is_record(function)
    ]
    assert not found, found


@pytest.mark.slow  # imports or reads every module of the package
def test_when_is_timestamp_outside_the_stored_records() -> None:
    """`time=` and `at=` only name fields of the stored records the page lists."""
    records = {
        "speechbandit.fleet.events.FleetEvent",
        "speechbandit.ledger.snapshot.Pending",
        "speechbandit.ledger.snapshot.RewardRecord",
        "speechbandit.ledger.snapshot.TailStep",
        "speechbandit.robot.encounter.TurnRecord",
    }
    found = [
        name
        for name, function in public_callables()
        for p in parameters(function)
        if p.name in ("time", "at")
        and name not in records
        and not name.startswith("speechbandit.ledger.events.")
    ]
    assert not found, found
    for record in records:
        assert f"`{record.rpartition('.')[2]}`" in PAGE.read_text(encoding="utf-8"), record


def policy_classes() -> list[type[Any]]:
    import speechbandit.policies as policies

    return [
        value
        for name in policies.__all__
        if inspect.isclass(value := getattr(policies, name)) and hasattr(value, "select")
    ]


def shape(function: Callable[..., Any]) -> list[tuple[str, str, object]]:
    return [(p.name, p.kind.name, p.default) for p in parameters(function)[1:]]


def test_policies_share_the_call_shapes_of_the_page() -> None:
    """select, update and propensities have the signatures docs/conventions.md gives."""
    empty = inspect.Parameter.empty
    for cls in policy_classes():
        assert shape(cls.select) == [
            ("context", "POSITIONAL_OR_KEYWORD", None),
            ("allowed", "KEYWORD_ONLY", None),
        ], cls
        # A policy learning several signals takes them as one more keyword (the page says so).
        extra = [("rewards", "KEYWORD_ONLY", None)] if getattr(cls, "signals", None) else []
        assert shape(cls.update) == [
            ("arm", "POSITIONAL_OR_KEYWORD", empty),
            ("reward", "POSITIONAL_OR_KEYWORD", empty),
            ("context", "KEYWORD_ONLY", None),
            ("timestamp", "KEYWORD_ONLY", None),
            *extra,
        ], cls
        assert shape(cls.propensities) == shape(cls.select), cls


@pytest.mark.slow  # imports or reads every module of the package
def test_reward_calls_take_the_decision_first_then_the_value() -> None:
    """Learner.reward, Robot.reward, Robot.rate and Console.rate: (decision_id, value, ...)."""
    checked = []
    for name, function in public_callables():
        names = [p.name for p in parameters(function)]
        if name.rpartition(".")[2] in ("reward", "rate") and "decision_id" in names:
            assert names[1] == "decision_id" and len(names) > 2, name
            assert parameters(function)[2].kind is inspect.Parameter.POSITIONAL_OR_KEYWORD, name
            checked.append(name)
    assert len(checked) >= 4, checked


@pytest.mark.slow  # imports or reads every module of the package
def test_anything_with_close_is_closable() -> None:
    """A public class holding a resource subclasses Closable (with works, close is idempotent)."""
    not_resources = {
        "speechbandit.rewards.Ballot",  # closes a vote, holds nothing
    }
    wrong = [
        name
        for name, value in public_callables()
        if inspect.isclass(value)
        and callable(getattr(value, "close", None))
        and not getattr(value, "_is_protocol", False)
        and not issubclass(value, Closable)
        and name not in not_resources
        and not name.startswith("speechbandit.cli.")
    ]
    assert not wrong, wrong
    import speechbandit.ledger.files as files
    import speechbandit.ledger.jsonl as jsonl
    import speechbandit.ledger.sqlite as sqlite
    import speechbandit.robot.listener as listener

    for cls in (sqlite.SQLiteStore, jsonl.JSONLStore, files.StoreFile, listener.LineListener):
        assert issubclass(cls, Closable), cls


#: Built-in exceptions a public call may raise: the protocols Python itself defines.
ALLOWED_BUILTIN = {
    "AttributeError": ("__getattr__",),  # PEP 562 and attribute lookups
    "KeyError": ("__getitem__",),  # the mapping protocol
    "NotImplementedError": None,  # an abstract hook
    "AssertionError": None,  # a testing law that failed, or unreachable code
    # The json/orjson ``default=`` hooks of the ledger's encoders: the encoder protocol is to
    # raise there, and the encoder turns it into its own error, which the ledger reports.
    "TypeError": ("_plain", "_refuse"),
    "ValueError": ("_refuse",),
}


@pytest.mark.slow  # imports or reads every module of the package
def test_no_bare_builtin_exceptions_are_raised() -> None:
    """Every raise in src names a speechbandit error (in the tree), not ValueError & co."""
    import builtins

    names = {
        name
        for name in dir(builtins)
        if isinstance(getattr(builtins, name), type)
        and issubclass(getattr(builtins, name), BaseException)
    }
    wrong = []

    def visit(node: ast.AST, function: str, path: Path) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                visit(child, child.name, path)
                continue
            if isinstance(child, ast.Raise) and child.exc is not None:
                called = child.exc.func if isinstance(child.exc, ast.Call) else child.exc
                if isinstance(called, ast.Name) and called.id in names:
                    allowed = ALLOWED_BUILTIN.get(called.id, ())
                    if allowed is not None and function not in allowed:
                        wrong.append(f"{path.relative_to(SOURCE)}:{child.lineno} raise {called.id}")
            visit(child, function, path)

    for path in sorted(SOURCE.rglob("*.py")):
        visit(ast.parse(path.read_text(encoding="utf-8")), "<module>", path)
    assert not wrong, wrong


def top_level_definitions(path: Path) -> Iterator[str]:
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name
        elif isinstance(node, ast.Assign):
            yield from (t.id for t in node.targets if isinstance(t, ast.Name))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            yield node.target.id


@pytest.mark.slow  # imports or reads every module of the package
def test_one_definition_per_public_name_across_the_package() -> None:
    """A public name is defined in one module only (re-exports are fine; two meanings are not)."""
    # Each command module of the CLI defines HELP and register() (one module per command);
    # PolicyFactory goes with the policy registry (issue 23 item 1).
    shared_shape = {"HELP", "register", "PolicyFactory"}
    where: dict[str, list[str]] = {}
    for module in public_modules():
        path = Path(module.__file__ or "")
        exported = set(public_names(module))
        for name in top_level_definitions(path):
            if name in exported and name not in shared_shape:
                where.setdefault(name, []).append(module.__name__)
    twice = {name: modules for name, modules in where.items() if len(modules) > 1}
    assert not twice, twice


#: Calls whose None means "absent" (a value not there), which the page allows; a None meaning
#: "maybe it happened" is not, and a new `X | None` return must be added here on purpose.
ABSENT_VALUES = {
    "ContextSpec.level_indices",  # None marks a context variable not given
    "Encounter.hear",  # the robot's answer, None when the encounter ended on this turn
    "Learner.reward_timeout",  # None: decisions never expire
    "Robot.current",  # no encounter open
    "Robot.last",  # no encounter yet
    "TemplateResponder.find_place",  # the visitor named no place
    "TemplateResponder.find_floor",  # the visitor named no floor
    "SotaDriver.bridge",  # not connected yet
    "SotaDriver.ping",  # on_failure="drop": a dropped command returns nothing (page: drop)
    "SotaDriver.state",  # the same
    "SotaEmulator.device",  # not serving on a pty
    "SotaEmulator.url",  # not serving on a socket
    "SerialPort.port",  # pyserial's own attributes
    "SerialPort.timeout",
    "SerialPort.write",
    "Interaction.outcome",  # a row with no reward for that signal
    "Table2Row.success_rate",  # no pulls: no rate
    "Table2Row.chosen_rate",
    "Table2Row.success_rate_pct",
    "Table2Row.chosen_rate_pct",
    "percent",  # of no rate
    "AuditLog.path",  # an audit log in memory
    "DeviceRegistry.get",  # no such device
    "DeviceRegistry.authenticate",  # an unknown token
    "SessionSigner.verify",  # a forged or expired cookie
    "FleetLink.first_id",  # an empty stream
    "FleetLink.last_id",
    "FleetLink.get_snapshot",  # no snapshot written yet
    "SQLiteStore.checkpoint",  # no checkpoint yet
    "fast_row",  # an event without the fast columns
    "Ballot.outcome",  # no majority yet
    "AudioSink.play",  # a sink that keeps no file
    "LineListener.listen",  # nothing said before the timeout
    "Listener.listen",
    "CameraListener.listen",  # nothing happened before the timeout
    "MicrophoneListener.listen",
    "PolicyLaw.skip_reason",  # the law applies: nothing to skip
    "ThompsonSampling.half_life",  # no wall-clock forgetting
    "Schedule.block_at",  # a moment outside every block
    "Schedule.next_block",  # the study is over
    "Table2Row.mean_reward",  # no pulls: no mean
    "fleet_key",  # no fleet key in the environment: entries go unsigned (with a warning)
    "line_seq",  # a line that starts with no sequence number (format 1, or damage)
    "RobotTurn.rate",  # a turn the robot did not speak
    "RobotTurn.verbosity",
    "Voice.speak",  # nothing to say
    "Deployment.context_source",  # robot.toml configures none
}


def returns_optional(function: Callable[..., Any]) -> bool:
    annotation = inspect.signature(function).return_annotation
    return isinstance(annotation, str) and (
        annotation.endswith("| None")
        or annotation.startswith("None |")
        or "Optional[" in annotation
    )


@pytest.mark.slow  # imports or reads every module of the package
def test_x_or_none_returns_are_absent_values_named_on_purpose() -> None:
    """A public call returning `X | None` is listed above with what its None means."""
    found = set()
    for _, function in public_callables():
        if not inspect.isclass(function):
            try:
                optional = returns_optional(function)
            except (TypeError, ValueError):
                continue
            if optional:
                qualified = function.__qualname__
                found.add(qualified)
    properties = {
        f"{cls.__qualname__}.{member}"
        for _, cls in public_callables()
        if inspect.isclass(cls)
        for member, attribute in vars(cls).items()
        if isinstance(attribute, property) and attribute.fget and returns_optional(attribute.fget)
    }
    unexplained = sorted((found | properties) - ABSENT_VALUES)
    assert not unexplained, f"return a value or raise, or explain the None: {unexplained}"
