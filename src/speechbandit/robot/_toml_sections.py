"""The ``robot.toml`` reader and its table parsers: every key checked, each error naming it.

:func:`~speechbandit.robot.config.parse_config` calls the parsers in turn
(layout, store, rewards, policy, context, fleet, robot, speech, responder,
persona, input, perception); each returns the :class:`~speechbandit.robot.config.RobotConfig`
fields of its table. Split out of :mod:`speechbandit.robot.config`, which
re-exports the public constants.
"""

from __future__ import annotations

import shutil
import subprocess
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

from ..adapters.gpt.knowledge import LANGUAGES
from ..arms import SPEECH_ARMS, Arm, find_arm
from ..checks import number
from ..context import PAPER_CONTEXT, Categorical, ContextSpec
from ..errors import InvalidArgumentError
from ..ledger import STORE_SUFFIXES
from ..ledger.learner import RESERVED_COLUMNS
from ..policies import policy_kinds
from ..policies._registry import init_parameters, policy_tags, registered_kinds
from ..rewards import (
    CLOSING_PHRASES,
    CompositeReward,
    ConversationClosure,
    GradedRating,
    MajorityVote,
    MinTurns,
    UserRating,
)
from .errors import ConfigError
from .persona import NEUTRAL_PERSONA, SOTA_PERSONA, VERBOSITIES, Persona
from .robot import SilenceTimeouts


def _buildable(kinds: Mapping[str, type]) -> tuple[str, ...]:
    """The registered kinds robot.toml can build from arms (not wrappers), thompson first;
    ``cold-start`` is Thompson sampling behind its cold start."""
    own = [kind for kind, cls in kinds.items() if not policy_tags(cls).wraps]
    return ("thompson", "cold-start", *sorted(k for k in own if k != "thompson"))


def _contextual(kinds: Mapping[str, type]) -> dict[str, frozenset[str]]:
    """Each contextual kind's ``[policy]`` options: its ``__init__`` parameters but arms, spec."""
    return {
        kind: frozenset(init_parameters(cls)) - {"arms", "spec"}
        for kind, cls in sorted(kinds.items())
        if policy_tags(cls).contextual and not policy_tags(cls).wraps
    }


#: The ``[policy] kind`` values robot.toml can build: every registered kind that is built
#: from arms (read from :func:`~speechbandit.policy_kinds`; a kind registered later is
#: accepted too).
POLICY_KINDS: Final = _buildable(registered_kinds())

#: The ``[policy]`` options of each contextual kind (beside kind, seed, arms, replace and
#: pulls_per_arm, which every kind takes): its ``__init__`` parameters; a key of another
#: kind is refused.
CONTEXTUAL_KINDS: Final[Mapping[str, frozenset[str]]] = _contextual(registered_kinds())
_CONTEXTUAL_KEYS: Final = frozenset().union(*CONTEXTUAL_KINDS.values()) - {"forgetting"}

#: The rate levels of the speech arms, the only keys ``[speech] rates`` takes.
RATE_LEVELS: Final = ("slow", "normal", "fast")

#: The ``[speech] engine`` values (``openjtalk``: Japanese offline, extra ``ja``).
SPEECH_ENGINES: Final = ("espeak", "google", "openjtalk", "none")

#: Where R_c and R_t can come from.
REWARD_ORIGINS: Final = ("transcript", "observers", "off")

# [camera] and [microphone]: the hands-free loop (docs/perception.md).
_PERCEPTION_SECTIONS: Final = {
    "camera": {
        "source",
        "near",
        "far",
        "arrive_after",
        "leave_after",
        "focal_length",
        "profiles",
        "bodies",
    },
    "microphone": {
        "recognizer",
        "source",
        "language",
        "pause",
        "vad",
        "threshold",
        "device",
        "grammar",
        "model",
        "base_url",
        "endpoint",
        "credentials_file",
    },
}

_SECTIONS: Final = {
    "store": {"path", "learn_from", "reward_timeout", "timeout_outcome", "robot_id", "transcripts"},
    "policy": {
        "kind",
        "pulls_per_arm",
        "cold_start",
        "forgetting",
        "seed",
        "arms",
        "replace",
        *_CONTEXTUAL_KEYS,
    },
    "context": {"operator", "ask_direction", "variables"},
    "fleet": {"url", "name"},
    "robot": {"port", "timeout", "retries", "reconnect_delay", "gesture_limit"},
    "speech": {
        "engine",
        "voice",
        "words_per_minute",
        "language_code",
        "voice_name",
        "credentials_file",
        "rates",
        "output",
        "wav_dir",
        "player",
    },
    "responder": {
        "kind",
        "model",
        "base_url",
        "api",
        "language",
        "timeout",
        "max_retries",
        "fallback",
    },
    "rewards": {
        "closure",
        "closing_phrases",
        "turns",
        "min_turns",
        "rating",
        "rating_scale",
        "rating_threshold",
        "observers",
        "vote_timeout",
        "composite",
        "composite_signal",
        "composite_missing",
    },
    "input": {"kind", "silence_timeout", "silence_first", "silence_between", "silence_after"},
    "persona": {"preset", "name", "place", "language", "farewell"},
    "greetings": set(VERBOSITIES),
    **_PERCEPTION_SECTIONS,
}
_OBSERVER_KEYS: Final = {"signal", "voters", "tie", "names"}


class _Reader:
    """The parsed document, and errors that name the file, the table and the key."""

    def __init__(self, data: Mapping[str, Any], name: str, base: Path) -> None:
        self.data = data
        self.name = name
        self.root = base

    def fail(self, section: str, key: str, problem: str) -> ConfigError:
        where = f"[{section}] {key}" if key else f"[{section}]"
        return ConfigError(f"{self.name}: {where}: {problem}")

    def table(self, section: str) -> Mapping[str, Any]:
        value = self.data.get(section, {})
        if not isinstance(value, Mapping):
            raise ConfigError(f"{self.name}: {section}: must be a table ([{section}])")
        return value

    def has(self, section: str, key: str) -> bool:
        return key in self.table(section)

    def get(
        self,
        section: str,
        key: str,
        kind: type | tuple[type, ...],
        default: Any,
        *,
        choices: tuple[Any, ...] | None = None,
    ) -> Any:
        """A value of TOML type ``kind`` (not a number: see :meth:`number`)."""
        table = self.table(section)
        if key not in table:
            return default
        value = table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
            names = " or ".join(k.__name__ for k in kinds).replace("str", "a string")
            raise self.fail(section, key, f"must be {names}, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(
                section, key, f"must be one of {', '.join(map(str, choices))}; got {value!r}"
            )
        return value

    def number(self, section: str, key: str, default: Any, **bounds: Any) -> Any:
        """A number checked by :mod:`speechbandit.checks` (ints for ``integer=True``)."""
        table = self.table(section)
        if key not in table:
            return default
        check = number(**bounds)
        try:
            return check.check(key, table[key])
        except InvalidArgumentError:
            raise self.fail(
                section, key, f"must be {check.describe()}, got {table[key]!r}"
            ) from None

    def text(self, section: str, key: str, default: str | None) -> str | None:
        value: str | None = self.get(section, key, str, default)
        if value is not None and not value.strip():
            raise self.fail(section, key, "must be a non-empty string")
        return value

    def path(self, section: str, key: str, default: str | None) -> Path | None:
        value = self.get(section, key, str, default)
        if value is None:
            return None
        if not value.strip():
            raise self.fail(section, key, "must be a non-empty path")
        found = Path(value).expanduser()
        return found if found.is_absolute() else self.root / found

    def new_file(self, section: str, key: str, path: Path) -> Path:
        """``path`` for a file the robot writes: its folder must exist, and it is no folder."""
        if path.is_dir():
            raise self.fail(section, key, f"{str(path)!r} is a folder, not a file")
        if not path.parent.is_dir():
            raise self.fail(
                section,
                key,
                f"the folder {str(path.parent)!r} does not exist; make it first "
                "(a new file is created only in an existing folder)",
            )
        return path


# -- the steps of parse_config -----------------------------------------------------


def _check_layout(r: _Reader) -> None:
    """Every table and key is one robot.toml knows (a typo never passes silently)."""
    for section in r.data:
        if section not in _SECTIONS:
            raise ConfigError(
                f"{r.name}: [{section}]: unknown table; the tables are {', '.join(_SECTIONS)}"
            )
        allowed = _SECTIONS[section]
        for key in r.table(section):
            if key not in allowed:
                raise r.fail(
                    section, key, f"unknown key; [{section}] takes {', '.join(sorted(allowed))}"
                )


def _store(r: _Reader) -> dict[str, Any]:
    if not r.has("store", "path"):
        raise r.fail(
            "store", "path", f"is required (the ledger store, *{', *'.join(STORE_SUFFIXES)})"
        )
    store = r.path("store", "path", None)
    assert store is not None
    if store.suffix not in STORE_SUFFIXES:
        raise r.fail(
            "store", "path", f"must end in {' or '.join(STORE_SUFFIXES)}, got {store.name!r}"
        )
    if store.is_dir():
        raise r.fail("store", "path", f"{str(store)!r} is a folder, not a store file")
    transcripts = r.path("store", "transcripts", None)
    timeout = r.number("store", "reward_timeout", None, low=0, low_open=True)
    return {
        "store": store,
        "transcripts": None
        if transcripts is None
        else r.new_file("store", "transcripts", transcripts),
        "reward_timeout": None if timeout is None else float(timeout),
        "timeout_outcome": r.get(
            "store", "timeout_outcome", str, "no_reward", choices=("no_reward", "failure")
        ),
        "robot_id": r.text("store", "robot_id", None),
    }


def _origin(r: _Reader, key: str, value: object) -> str:
    """``[rewards] closure`` / ``turns``: true/false (the old spelling) or an origin name."""
    if value is True:
        return "transcript"
    if value is False:
        return "off"
    if value not in REWARD_ORIGINS:
        raise r.fail(
            "rewards",
            key,
            f"must be one of {', '.join(REWARD_ORIGINS)} (or true/false); got {value!r}",
        )
    return str(value)


def _observer(r: _Reader, position: int, entry: object) -> MajorityVote:
    key = f"observers[{position}]"
    if not isinstance(entry, Mapping):
        raise r.fail("rewards", key, "must be a table ([[rewards.observers]])")
    unknown = sorted(set(entry) - _OBSERVER_KEYS)
    if unknown:
        raise r.fail(
            "rewards",
            f"{key}.{unknown[0]}",
            f"unknown key; takes {', '.join(sorted(_OBSERVER_KEYS))}",
        )
    if "signal" not in entry:
        raise r.fail("rewards", f"{key}.signal", "is required (R_c, R_t, ...)")
    signal = entry["signal"]
    if not isinstance(signal, str) or not signal.strip():
        raise r.fail("rewards", f"{key}.signal", f"must be a non-empty string, got {signal!r}")
    if signal in RESERVED_COLUMNS:
        raise r.fail(
            "rewards",
            f"{key}.signal",
            f"{signal!r} is a column of the interaction table, not a signal",
        )
    if signal in ("R_u", "R_u_graded", "rating"):
        raise r.fail(
            "rewards",
            f"{key}.signal",
            f"{signal} comes from the visitor's rating (/rate, the tablet), not from observers",
        )
    voters = entry.get("voters", 3)
    if isinstance(voters, bool) or not isinstance(voters, int) or not 1 <= voters <= 99:
        raise r.fail(
            "rewards", f"{key}.voters", f"must be a whole number in [1, 99], got {voters!r}"
        )
    tie = entry.get("tie", "no_reward")
    if tie not in ("no_reward", "failure", "success"):
        raise r.fail(
            "rewards", f"{key}.tie", f"must be one of no_reward, failure, success; got {tie!r}"
        )
    names = entry.get("names")
    if names is not None and (
        not isinstance(names, list)
        or not all(isinstance(n, str) and n.strip() for n in names)
        or len(set(names)) != len(names)
        or len(names) < voters
    ):
        raise r.fail(
            "rewards",
            f"{key}.names",
            f"must be at least {voters} different non-empty names, got {names!r}",
        )
    return MajorityVote(voters, signal=signal, tie=tie, observers=names)


def _rewards(r: _Reader) -> dict[str, Any]:
    """R_c, R_t and R_u's sources; observers per signal; transcript values beside the votes."""
    observers: dict[str, MajorityVote] = {}
    for position, entry in enumerate(r.get("rewards", "observers", list, [])):
        vote = _observer(r, position, entry)
        if vote.signal in observers:
            raise r.fail(
                "rewards", f"observers[{position}].signal", f"{vote.signal} is voted on twice"
            )
        observers[vote.signal] = vote
    closure_from = _origin(r, "closure", r.get("rewards", "closure", (bool, str), True))
    turns_from = _origin(r, "turns", r.get("rewards", "turns", (bool, str), "transcript"))
    count = r.number("rewards", "min_turns", 2, integer=True, low=0, high=1000)
    if count == 0:
        if r.has("rewards", "turns") and turns_from != "off":
            raise r.fail("rewards", "min_turns", "must be >= 1 when turns is on")
        turns_from = "off"
    for signal, origin, key in (("R_c", closure_from, "closure"), ("R_t", turns_from, "turns")):
        if signal in observers and origin == "transcript":
            raise r.fail(
                "rewards",
                "observers",
                f'{signal} comes from observers: set {key} = "observers" (the transcript\'s '
                f'value is then recorded beside it as {signal}_transcript) or {key} = "off"',
            )
        if origin == "observers" and signal not in observers:
            observers[signal] = MajorityVote(3, signal=signal)
    phrases = r.get("rewards", "closing_phrases", list, list(CLOSING_PHRASES))
    closure: ConversationClosure | None = None
    if closure_from != "off":
        signal = "R_c" if closure_from == "transcript" else "R_c_transcript"
        try:
            closure = ConversationClosure(phrases, signal=signal)
        except InvalidArgumentError as exc:
            raise r.fail("rewards", "closing_phrases", str(exc)) from None
    min_turns: MinTurns | None = None
    if turns_from != "off":
        min_turns = MinTurns(
            count, signal="R_t" if turns_from == "transcript" else "R_t_transcript"
        )
    rating: UserRating | GradedRating | None = None
    kind = r.get("rewards", "rating", (bool, str), True)
    if kind not in (True, False, "graded"):
        raise r.fail("rewards", "rating", f'must be true, false or "graded"; got {kind!r}')
    if kind is not False:
        scale = r.number("rewards", "rating_scale", 7, integer=True, low=2, high=100)
        if kind == "graded":  # the scaled rating itself, stored as R_u_graded
            if r.has("rewards", "rating_threshold"):
                raise r.fail("rewards", "rating_threshold", 'has no use with rating = "graded"')
            rating = GradedRating(scale)
        else:
            threshold = r.number("rewards", "rating_threshold", 6, integer=True, low=1, high=scale)
            rating = UserRating(scale, threshold)
    vote_timeout = r.number("rewards", "vote_timeout", None, low=0, low_open=True)
    composites: tuple[CompositeReward, ...] = ()
    if r.has("rewards", "composite"):  # a weighted reward of the others, stored as its own signal
        weights = r.get("rewards", "composite", dict, {})
        signal = r.get("rewards", "composite_signal", str, "composite")
        missing = r.get("rewards", "composite_missing", str, "wait")
        try:
            composites = (CompositeReward(weights, missing=missing, signal=signal),)
        except InvalidArgumentError as exc:
            raise r.fail("rewards", "composite", str(exc)) from None
    return {
        "closure": closure,
        "min_turns": min_turns,
        "rating": rating,
        "observers": tuple(observers.values()),
        "vote_timeout": None if vote_timeout is None else float(vote_timeout),
        "composites": composites,
    }


def _learn_from(r: _Reader, rewards: Mapping[str, Any]) -> str:
    observed = [vote.signal for vote in rewards["observers"]]
    learn_from = r.get("store", "learn_from", str, "R_u")
    composed = [c.signal for c in rewards["composites"]]
    known = ["R_u", "R_u_graded", "R_c", "R_t", *observed, *composed]
    if learn_from not in known:
        raise r.fail(
            "store",
            "learn_from",
            "must be one of R_u, R_u_graded, R_c, R_t, an observed signal or the composite's; "
            f"got {learn_from!r}",
        )
    graded = isinstance(rewards["rating"], GradedRating)
    sources = {
        "R_u": rewards["rating"] is not None and not graded,
        "R_u_graded": graded,
        "R_c": rewards["closure"] is not None and rewards["closure"].signal == "R_c",
        "R_t": rewards["min_turns"] is not None and rewards["min_turns"].signal == "R_t",
    }
    if learn_from in sources and not sources[learn_from] and learn_from not in observed:
        hint = {
            "R_u": ' (rating = "graded" gives R_u_graded instead)',
            "R_u_graded": ' (set rating = "graded")',
        }.get(learn_from, "")
        raise r.fail(
            "store",
            "learn_from",
            f"{learn_from} has no source: it is turned off in [rewards]{hint}",
        )
    return str(learn_from)


def _policy_options(r: _Reader, kind: str, spec: ContextSpec) -> dict[str, Any]:
    """The contextual kinds' options, each checked; an option of another kind is refused."""
    contextual = _contextual(policy_kinds())
    takes = contextual.get(kind, frozenset())
    for key in sorted(_CONTEXTUAL_KEYS | {"forgetting"}):
        if r.has("policy", key) and key not in takes:
            if key == "forgetting" and kind not in contextual:
                continue  # the context-free kinds' own key
            owners = [k for k, keys in contextual.items() if key in keys]
            raise r.fail(
                "policy",
                key,
                f"is an option of kind = {' or '.join(repr(o) for o in owners)}, "
                f"not of kind = {kind!r}",
            )
    options: dict[str, Any] = {}
    positive: dict[str, Any] = {"low": 0.0, "low_open": True, "high": 1e6}
    if kind == "logistic-thompson":
        for key in ("prior_precision", "interaction_precision", "exploration"):
            if r.has("policy", key):
                options[key] = float(r.number("policy", key, None, **positive))
        if r.has("policy", "covariance"):
            options["covariance"] = r.get(
                "policy", "covariance", str, "full", choices=("diagonal", "full")
            )
    elif kind == "stratified-thompson":
        if r.has("policy", "by"):
            by = r.get("policy", "by", list, None)
            strata = [v.name for v in spec.variables if isinstance(v, Categorical)]
            if not by or len(set(map(str, by))) != len(by):
                raise r.fail("policy", "by", "must name one or more context variables, each once")
            for name in by:
                if name not in strata:
                    raise r.fail(
                        "policy",
                        "by",
                        f"{name!r} is not a categorical context variable; "
                        f"the variables are {', '.join(strata)}",
                    )
            options["by"] = tuple(by)
        if r.has("policy", "pooling"):
            options["pooling"] = r.get(
                "policy", "pooling", str, "partial", choices=("partial", "none")
            )
        if r.has("policy", "strength"):
            options["strength"] = float(r.number("policy", "strength", None, **positive))
        if r.has("policy", "prior"):
            prior = r.get("policy", "prior", list, None)
            check = number(**positive)
            try:
                if len(prior) != 2:
                    raise InvalidArgumentError("two numbers")
                options["prior"] = tuple(float(check.check("prior", v)) for v in prior)
            except InvalidArgumentError:
                raise r.fail(
                    "policy", "prior", f"must be [alpha, beta], two numbers > 0; got {prior!r}"
                ) from None
    elif kind == "linucb":
        if r.has("policy", "alpha"):
            options["alpha"] = float(r.number("policy", "alpha", None, low=0.0, high=1e6))
        if r.has("policy", "ridge"):
            options["ridge"] = float(r.number("policy", "ridge", None, **positive))
    return options


def _policy(r: _Reader, spec: ContextSpec = PAPER_CONTEXT) -> dict[str, Any]:
    kind = r.get("policy", "kind", str, "thompson", choices=_buildable(policy_kinds()))
    options = _policy_options(r, kind, spec)
    if r.has("policy", "cold_start"):
        if r.has("policy", "pulls_per_arm"):
            raise r.fail("policy", "cold_start", "is the old name of pulls_per_arm: give one")
        warnings.warn(
            f"{r.name}: [policy] cold_start is renamed pulls_per_arm; the old name goes in "
            "the next release",
            DeprecationWarning,
            stacklevel=4,
        )
        pulls = r.number("policy", "cold_start", 5, integer=True, low=0, high=10**6)
    else:
        pulls = r.number("policy", "pulls_per_arm", 5, integer=True, low=0, high=10**6)
    arms: list[Arm] = []
    for arm_name in r.get("policy", "arms", list, [arm.name for arm in SPEECH_ARMS]):
        try:
            arms.append(find_arm(SPEECH_ARMS, arm_name))
        except InvalidArgumentError:
            raise r.fail(
                "policy",
                "arms",
                f"{arm_name!r} is not one of {', '.join(a.name for a in SPEECH_ARMS)}",
            ) from None
    if len(set(arms)) != len(arms) or not arms:
        raise r.fail("policy", "arms", "must name at least one arm, each once")
    return {
        "policy_kind": kind,
        "pulls_per_arm": pulls,
        "replace_policy": r.get("policy", "replace", bool, False),
        "forgetting": float(
            r.number("policy", "forgetting", 1.0, low=0.0, high=1.0, low_open=True)
        ),
        "seed": r.number("policy", "seed", None, integer=True, low=0, high=2**63 - 1),
        "arms": tuple(arms),
        "policy_options": options,
    }


def _spec(r: _Reader) -> ContextSpec:
    """``[context] variables``: name = [levels, baseline first]; the paper's by default."""
    declared = r.get("context", "variables", dict, None)
    if declared is None:
        return PAPER_CONTEXT
    if not declared:
        raise r.fail("context", "variables", "must declare at least one variable")
    from ..context import Continuous

    variables: dict[str, Any] = {}
    for name, levels in declared.items():
        key = f"variables.{name}"
        if isinstance(levels, Mapping):
            unknown = sorted(set(levels) - {"center", "scale", "low", "high"})
            if unknown:
                raise r.fail(
                    "context", f"{key}.{unknown[0]}", "unknown key; takes center, scale, low, high"
                )
            try:
                variables[name] = Continuous(
                    name,
                    levels.get("center", 0.0),
                    levels.get("scale", 1.0),
                    low=levels.get("low"),
                    high=levels.get("high"),
                )
            except (InvalidArgumentError, TypeError, ValueError) as exc:
                raise r.fail("context", key, str(exc)) from None
        elif (
            isinstance(levels, list)
            and len(levels) >= 2
            and all(isinstance(level, str) and level.strip() for level in levels)
        ):
            variables[name] = tuple(levels)
        else:
            raise r.fail(
                "context",
                key,
                "must be a list of two or more levels (the baseline first) or a table "
                f"{{center = ..., scale = ...}}; got {levels!r}",
            )
    try:
        return ContextSpec(variables)
    except InvalidArgumentError as exc:
        raise r.fail("context", "variables", str(exc)) from None


def _context(r: _Reader) -> dict[str, Any]:
    """``[context]``: the spec, the operator's variables, the ask-direction detector."""
    spec = _spec(r)
    operator = r.get("context", "operator", (bool, list), False)
    if operator is True:
        names: list[Any] = ["crowd", "group"]
    elif operator is False:
        names = []
    else:
        names = operator
        if not names or len(set(map(str, names))) != len(names):
            raise r.fail("context", "operator", "must be true, false or a list of variables")
    for name in names:
        if name not in spec.names or not isinstance(spec.variable(name), Categorical):
            raise r.fail(
                "context",
                "operator",
                f"{name!r} is not a categorical variable of the context; the variables are "
                f"{', '.join(spec.names)} (declare it in [context] variables)",
            )
    ask = r.get("context", "ask_direction", bool, False)
    if ask and (
        "ask_direction" not in spec.names
        or not isinstance(spec.variable("ask_direction"), Categorical)
        or len(spec.levels("ask_direction")) != 2
    ):
        raise r.fail(
            "context",
            "ask_direction",
            "needs a variable ask_direction with two levels (not asking, asking) in the "
            "context; [context] variables has none",
        )
    return {
        "context_spec": spec,
        "context_operator": tuple(str(n) for n in names),
        "context_ask_direction": ask,
    }


def _fleet(r: _Reader, robot_id: str | None) -> dict[str, Any]:
    """``[fleet]``: the Redis URL (no credentials in it) and the fleet's name."""
    if "fleet" not in r.data:
        return {"fleet_url": None, "fleet_name": None}
    import urllib.parse

    for key in ("url", "name"):
        if not r.has("fleet", key):
            raise r.fail("fleet", key, "is required in a [fleet] table")
    url = r.text("fleet", "url", None)
    assert url is not None
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("redis", "rediss") or not parts.hostname:
        raise r.fail(
            "fleet",
            "url",
            "must be a redis:// or rediss:// URL with a host, e.g. redis://127.0.0.1:6379/0",
        )
    if parts.username is not None or parts.password is not None:
        raise r.fail(
            "fleet",
            "url",
            "must not hold a user name or password: set SPEECHBANDIT_FLEET_USERNAME and "
            "SPEECHBANDIT_FLEET_PASSWORD (or SPEECHBANDIT_FLEET_PASSWORD_FILE) in the "
            "environment instead (docs/fleet.md)",
        )
    if parts.query or parts.fragment:
        raise r.fail("fleet", "url", "takes no query options")
    name = r.text("fleet", "name", None)
    from ..fleet.link import check_fleet_name

    try:
        check_fleet_name(name)
    except InvalidArgumentError as exc:
        raise r.fail("fleet", "name", str(exc)) from None
    if robot_id is None:
        raise r.fail(
            "store", "robot_id", "is required with [fleet] (each robot of a fleet has its own id)"
        )
    return {"fleet_url": url, "fleet_name": name}


def _check_port(r: _Reader, port: str) -> None:
    """A device path, or a pyserial URL whose network form has a host and a port number."""
    scheme, sep, rest = port.partition("://")
    if not sep or scheme not in ("socket", "rfc2217"):
        return
    host, colon, number_text = rest.split("?")[0].rpartition(":")
    if not colon or not host or not number_text.isdigit() or not 0 < int(number_text) < 65536:
        raise r.fail(
            "robot",
            "port",
            f"{port!r} needs a host and a port number: {scheme}://HOST:PORT "
            f"(e.g. {scheme}://127.0.0.1:7000)",
        )


def _robot(r: _Reader) -> dict[str, Any]:
    port = r.text("robot", "port", None)
    if port is not None:
        _check_port(r, port)
    return {
        "robot_port": port,
        "robot_timeout": float(r.number("robot", "timeout", 0.25, low=0, low_open=True, high=60)),
        "robot_retries": r.number("robot", "retries", 2, integer=True, low=0, high=100),
        "robot_reconnect_delay": float(
            r.number("robot", "reconnect_delay", 0.5, low=0, low_open=True, high=3600)
        ),
        "gesture_limit": r.number("robot", "gesture_limit", 3, integer=True, low=1, high=100),
    }


def _espeak_voice(r: _Reader, voice: str) -> None:
    """The voice exists in the installed espeak-ng (asked before anything starts)."""
    program = shutil.which("espeak-ng")
    if program is None:
        raise r.fail(
            "speech",
            "engine",
            'espeak needs espeak-ng installed (apt install espeak-ng), or set engine = "none"',
        )
    try:
        done = subprocess.run(
            [program, "-q", "-v", voice, "x"], capture_output=True, timeout=20, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise r.fail("speech", "voice", f"cannot ask espeak-ng about it: {exc}") from None
    if done.returncode != 0:
        raise r.fail(
            "speech", "voice", f"espeak-ng has no voice {voice!r} (espeak-ng --voices lists them)"
        )


def _speech(r: _Reader) -> dict[str, Any]:
    engine = r.get("speech", "engine", str, "espeak", choices=SPEECH_ENGINES)
    options: dict[str, Any] = {}
    if engine == "espeak":
        voice = r.text("speech", "voice", "en")
        assert voice is not None
        if voice.startswith("-") or any(c.isspace() for c in voice):
            raise r.fail("speech", "voice", f"is not an espeak-ng voice name: {voice!r}")
        options["voice"] = voice
        options["words_per_minute"] = r.number(
            "speech", "words_per_minute", 175, integer=True, low=40, high=225
        )
    elif engine == "google":
        for key in ("language_code", "voice_name"):
            value = r.text("speech", key, None)
            if value is not None:
                options[key] = value
        credentials = r.path("speech", "credentials_file", None)
        if credentials is not None:
            options["credentials_file"] = credentials
    rates = r.get("speech", "rates", dict, None)
    if rates is not None:
        for level, value in rates.items():
            if level not in RATE_LEVELS:
                raise r.fail(
                    "speech",
                    f"rates.{level}",
                    f"unknown rate level; the levels are {', '.join(RATE_LEVELS)}",
                )
            check = number(low=0.25, high=2.0)
            try:
                check.check(level, value)
            except InvalidArgumentError:
                raise r.fail(
                    "speech", f"rates.{level}", f"must be {check.describe()}, got {value!r}"
                ) from None
        rates = {str(k): float(v) for k, v in rates.items()}
    player = r.get("speech", "player", list, ["aplay", "-q", "-"])
    if not player or not all(isinstance(p, str) and p for p in player):
        raise r.fail("speech", "player", "must be a non-empty list of strings")
    output = r.get("speech", "output", str, "wav", choices=("wav", "play", "none"))
    wav_dir = r.path("speech", "wav_dir", "audio")
    assert wav_dir is not None
    if output == "wav" and wav_dir.exists() and not wav_dir.is_dir():
        raise r.fail("speech", "wav_dir", f"{str(wav_dir)!r} is a file, not a folder")
    if engine == "espeak":
        _espeak_voice(r, options["voice"])
    return {
        "speech_engine": engine,
        "speech_options": options,
        "rates": rates,
        "output": output,
        "wav_dir": wav_dir,
        "player": tuple(player),
    }


def _responder(r: _Reader) -> dict[str, Any]:
    kind = r.get("responder", "kind", str, "template", choices=("template", "openai"))
    options: dict[str, Any] = {}
    if kind == "openai":
        model = r.text("responder", "model", None)
        if not model:
            raise r.fail("responder", "model", "is required for kind = 'openai'")
        options["model"] = model
        for key in ("base_url", "api", "language"):
            value = r.text("responder", key, None)
            if value is not None:
                options[key] = value
        options["timeout"] = float(
            r.number("responder", "timeout", 20.0, low=0, low_open=True, high=600)
        )
        options["max_retries"] = r.number(
            "responder", "max_retries", 2, integer=True, low=0, high=10
        )
    fallback = r.text("responder", "fallback", "Sorry, I cannot answer that right now.")
    return {"responder_kind": kind, "responder_options": options, "fallback": fallback}


def _persona(r: _Reader) -> Persona:
    """``[persona]`` (a preset, name, place, language, farewell) and ``[greetings]``."""
    preset = r.get("persona", "preset", str, "neutral", choices=("neutral", "sota"))
    base = SOTA_PERSONA if preset == "sota" else NEUTRAL_PERSONA
    name = r.text("persona", "name", base.name)
    place = r.text("persona", "place", base.place)
    language = r.get("persona", "language", str, base.language, choices=LANGUAGES)
    farewell = r.text("persona", "farewell", None)
    greetings = {}
    for level in VERBOSITIES:
        text = r.text("greetings", level, None)
        if text is not None:
            greetings[level] = text
    # The preset's knowledge base (the demo mall's directions) goes only with its
    # own place: a robot that says it stands elsewhere must not give the mall's way.
    same_place = {"knowledge": dict(base.knowledge)} if place == base.place else {}
    return Persona(
        name=name,
        place=place,
        language=language,
        greetings={language: greetings} if greetings else {},
        farewells={language: farewell} if farewell else {},
        **same_place,
    )


def _silence(r: _Reader) -> SilenceTimeouts:
    r.get("input", "kind", str, "stdin", choices=("stdin",))
    every = r.number("input", "silence_timeout", None, low=0, low_open=True, high=3600)
    defaults = SilenceTimeouts() if every is None else SilenceTimeouts.of(every)
    return SilenceTimeouts(
        first=r.number("input", "silence_first", defaults.first, low=0, low_open=True, high=3600),
        between=r.number(
            "input", "silence_between", defaults.between, low=0, low_open=True, high=3600
        ),
        after=r.number("input", "silence_after", defaults.after, low=0, low_open=True, high=3600),
    )


def _japanese_speech(r: _Reader, speech: dict[str, Any], persona: Persona) -> dict[str, Any]:
    """Japanese speaks with Open JTalk when installed; espeak-ng given kanji is warned of."""
    from ._perception import japanese_speech

    return japanese_speech(r, speech, persona)


def _perception(r: _Reader, persona: Persona) -> dict[str, Any]:
    """``[camera]`` and ``[microphone]`` (docs/perception.md)."""
    from ._perception import perception_tables

    return perception_tables(r, persona)
