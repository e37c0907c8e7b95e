"""``robot.toml``: the learner, adapters and rewards of a deployment, checked key by key.

:func:`load_config` reads and validates the file; every error names the
file, the table and the key (``robot.toml: [speech] engine: must be one of
espeak, google, openjtalk, none; got 'espek'``) and everything is checked before
anything is created: a bad config leaves no store, no lock and no folder.
:meth:`RobotConfig.open` opens the ledger (creating or resuming the store),
the adapters and the :class:`~speechbandit.robot.Robot`. Relative paths are
relative to the file's directory. The format is in docs/robot.md, and
examples/robot.toml is its example as a file.

Examples
--------
>>> cfg = parse_config({"store": {"path": "mall.db"}}, base=".")
>>> cfg.learn_from, cfg.speech_engine, cfg.responder_kind, cfg.robot_port, cfg.policy_kind
('R_u', 'espeak', 'template', None, 'thompson')
>>> parse_config({"store": {"path": "a.db", "learn_from": "R_x"}}, base=".")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
speechbandit.errors.ConfigError: robot.toml: [store] learn_from: must be one of R_u, ...
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import attrs

from .._toml import parse_toml
from ..adapters.gpt.knowledge import LANGUAGES
from ..arms import SPEECH_ARMS, Arm, find_arm
from ..checks import number
from ..closable import Closable
from ..context import PAPER_CONTEXT, AskDirectionDetector, Categorical, ContextSource, ContextSpec
from ..errors import InvalidArgumentError, InvalidStateError
from ..ledger import STORE_SUFFIXES, Learner
from ..ledger.learner import RESERVED_COLUMNS
from ..policies import ColdStart, policy_kinds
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
from .audio import AudioSink, CommandPlayer, WavDirectory
from .errors import ConfigError
from .persona import NEUTRAL_PERSONA, SOTA_PERSONA, VERBOSITIES, Persona
from .robot import Robot, SilenceTimeouts

__all__ = [
    "POLICY_KINDS",
    "STORE_SUFFIXES",
    "ConfigError",
    "CONTEXTUAL_KINDS",
    "Deployment",
    "MergedContext",
    "RobotConfig",
    "load_config",
    "parse_config",
]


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


@attrs.frozen
class RobotConfig:
    """A checked ``robot.toml``: everything :meth:`open` needs."""

    source: str
    store: Path
    transcripts: Path | None
    learn_from: str
    reward_timeout: float | None
    timeout_outcome: str
    robot_id: str | None
    policy_kind: str
    pulls_per_arm: int
    replace_policy: bool
    forgetting: float
    seed: int | None
    arms: tuple[Arm, ...]
    robot_port: str | None
    robot_timeout: float
    robot_retries: int
    robot_reconnect_delay: float
    gesture_limit: int
    speech_engine: str
    speech_options: dict[str, Any]
    rates: dict[str, float] | None
    output: str
    wav_dir: Path
    player: tuple[str, ...]
    responder_kind: str
    responder_options: dict[str, Any]
    fallback: str
    closure: ConversationClosure | None
    min_turns: MinTurns | None
    rating: UserRating | GradedRating | None
    observers: tuple[MajorityVote, ...]
    vote_timeout: float | None
    silence_timeout: SilenceTimeouts
    persona: Persona
    #: The contextual kinds' options from ``[policy]`` (prior_precision, by, alpha...).
    policy_options: dict[str, Any] = attrs.field(factory=dict)
    #: The context variables (``[context] variables``; the paper's by default).
    context_spec: ContextSpec = PAPER_CONTEXT
    #: The variables the console's operator sets (``[context] operator``); () for none.
    context_operator: tuple[str, ...] = ()
    #: Whether the first utterance sets ``ask_direction`` (``[context] ask_direction``).
    context_ask_direction: bool = False
    #: ``[fleet] url`` and ``name`` (both None: no fleet).
    fleet_url: str | None = None
    fleet_name: str | None = None
    #: ``[camera]``: CameraListener's settings (None: visitors announced on stdin).
    camera: dict[str, Any] | None = None
    #: ``[microphone]``: the recognizer and MicrophoneListener's settings (None: typed words).
    microphone: dict[str, Any] | None = None
    #: ``[rewards] composite``: rewards combined from the others (none by default).
    composites: tuple[CompositeReward, ...] = ()

    @property
    def cold_start(self) -> int:
        """The old name of :attr:`pulls_per_arm`."""
        return self.pulls_per_arm

    @property
    def greetings(self) -> dict[str, str]:
        """The proximity greeting per verbosity, in the persona's language."""
        return dict(self.persona.greetings[self.persona.language])

    def open(
        self, *, operator: ContextSource | None = None, external_signals: tuple[str, ...] = ()
    ) -> Deployment:
        """Open the store (creating or resuming it), the adapters and the robot.

        ``operator`` is the console's :class:`~speechbandit.console.OperatorContext`,
        required when ``[context] operator`` is on (``run --console`` passes it);
        ``external_signals`` the signals another part stores (the console's
        observers' votes), given to the :class:`~speechbandit.robot.Robot`.
        """
        return Deployment(self, operator=operator, external_signals=external_signals)

    def operator_variables(self) -> dict[str, tuple[str, ...]]:
        """The variables the operator page sets, with their levels from the spec."""
        return {name: self.context_spec.levels(name) for name in self.context_operator}

    def policy(self) -> Any:
        """The policy ``[policy]`` describes (the stored one wins when resuming).

        The kind's class comes from the registry. A contextual kind gets the
        ``[context]`` spec, and the cold start when ``pulls_per_arm`` > 0; a
        Bayesian one always runs behind :class:`~speechbandit.ColdStart`; the
        others (uniform, the UCBs) run as they are.
        """
        seed = self.seed
        inner_seed = None if seed is None else seed + 1
        kind = "thompson" if self.policy_kind == "cold-start" else self.policy_kind
        cls = policy_kinds()[kind]
        tags = policy_tags(cls)
        options = dict(self.policy_options)
        if tags.forgetting and "forgetting" in init_parameters(cls):
            options.setdefault("forgetting", self.forgetting)
        if tags.contextual:
            options["spec"] = self.context_spec
        inner = cls(self.arms, seed=seed, **options)
        if (tags.contextual and self.pulls_per_arm == 0) or not (tags.contextual or tags.bayesian):
            return inner
        return ColdStart(inner, pulls_per_arm=self.pulls_per_arm, seed=inner_seed)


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


def parse_config(
    data: Mapping[str, Any], *, base: str | os.PathLike[str], name: str = "robot.toml"
) -> RobotConfig:
    """Check a parsed TOML document; relative paths are taken from ``base``.

    Every table is checked in turn (layout, store, rewards, policy, robot,
    speech, responder, persona, input) before anything is created.
    """
    r = _Reader(data, name, Path(base))
    _check_layout(r)
    store = _store(r)
    rewards = _rewards(r)
    learn_from = _learn_from(r, rewards)
    context = _context(r)
    persona = _persona(r)
    responder = _responder(r)
    if responder["responder_kind"] == "template" and not persona.knowledge:
        raise r.fail(
            "persona",
            "place",
            f"{persona.place!r} is not the demo mall, and the template responder knows only "
            "the mall's directions: use [responder] kind = 'openai' (an LLM told about your "
            "place), or leave place unset",
        )
    return RobotConfig(
        source=name,
        learn_from=learn_from,
        **store,
        **_policy(r, context["context_spec"]),
        **context,
        **_fleet(r, store["robot_id"]),
        **_robot(r),
        **_japanese_speech(r, _speech(r), persona),
        **responder,
        **rewards,
        silence_timeout=_silence(r),
        persona=persona,
        **_perception(r, persona),
    )


def load_config(path: str | os.PathLike[str]) -> RobotConfig:
    """Read and check a ``robot.toml``; :class:`ConfigError` names the file, table and key."""
    file = Path(path)
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{file}: is a folder, not a robot.toml") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(
            f"{file}: not a text file in UTF-8 (byte {exc.start} is {raw[exc.start]:#04x}); "
            "robot.toml must be UTF-8 TOML"
        ) from None
    if "\x00" in text:
        raise ConfigError(f"{file}: not valid TOML: it holds NUL bytes (a binary file?)")
    data = parse_toml(text, name=str(file), error=ConfigError)
    return parse_config(data, base=file.resolve().parent, name=str(file))


def _differences(store: Path, policy: Any) -> str:
    """The [policy] settings that differ from the stored policy's, as text."""
    with Learner.open(store, readonly=True) as stored:
        old = stored.policy.config()
    new = policy.config()
    flat_old = {
        **old.get("policy_config", {}),
        **{k: v for k, v in old.items() if k != "policy_config"},
    }
    flat_new = {
        **new.get("policy_config", {}),
        **{k: v for k, v in new.items() if k != "policy_config"},
    }
    changes = [
        f"{key}: stored {flat_old.get(key)!r}, configured {flat_new.get(key)!r}"
        for key in sorted(set(flat_old) | set(flat_new))
        if key != "arms" and flat_old.get(key) != flat_new.get(key)
    ]
    if flat_old.get("arms") != flat_new.get("arms"):
        changes.append("arms differ")
    return "; ".join(changes) or f"stored {old.get('policy')}"


class MergedContext:
    """A :class:`~speechbandit.context.ContextSource` that asks several, the later winning per key.

    Every answer is checked against ``spec``: a variable the spec does not
    declare, or a level it does not list, is left out (logged), so the
    decision's context holds only what the policy can read.

    Examples
    --------
    >>> from speechbandit.console import OperatorContext
    >>> operator = OperatorContext()
    >>> _ = operator.set(crowd="yes")
    >>> merged = MergedContext([operator, AskDirectionDetector()])
    >>> merged.context(None)
    {'crowd': 'yes'}
    >>> merged.context("Where is the station?")
    {'crowd': 'yes', 'ask_direction': 'yes'}
    """

    def __init__(self, sources: Any, spec: ContextSpec = PAPER_CONTEXT) -> None:
        found = list(sources)
        if not found or not all(isinstance(s, ContextSource) for s in found):
            raise InvalidArgumentError(f"sources must be ContextSources, got {found!r}")
        self.sources = tuple(found)
        self.spec = spec

    def __repr__(self) -> str:
        return f"MergedContext({list(self.sources)!r})"

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """Every source's answer, merged in order; values the spec refuses are left out."""
        import logging

        from ..errors import ContextError

        merged: dict[str, object] = {}
        for source in self.sources:
            merged.update(source.context(utterance))
        checked: dict[str, object] = {}
        for key, value in merged.items():
            try:
                checked.update(self.spec.check({key: value}))
            except (ContextError, InvalidArgumentError) as exc:
                logging.getLogger("speechbandit.robot").warning("context left out: %s", exc)
        return checked


class Deployment(Closable):
    """The opened learner, adapters and robot of a :class:`RobotConfig`; close it when done.

    Opening resumes the store if it exists (the stored policy wins, its
    state included), so a restart continues where the robot stopped. The
    store is opened last: a robot or engine that cannot start leaves no store.
    """

    def __init__(
        self,
        config: RobotConfig,
        *,
        operator: ContextSource | None = None,
        external_signals: tuple[str, ...] = (),
    ) -> None:
        self.config = config
        self.external_signals = tuple(external_signals)
        if config.context_operator and operator is None:
            raise ConfigError(
                f"{config.source}: [context] operator: the operator sets the context on the "
                "console's status page: run with --console (or set operator = false)"
            )
        if operator is not None and not isinstance(operator, ContextSource):
            raise InvalidArgumentError(f"operator must be a ContextSource, got {operator!r}")
        self.operator = operator if config.context_operator else None
        self._stack = contextlib.ExitStack()
        try:
            self._open()
        except BaseException:
            self._stack.close()
            raise

    def _open(self) -> None:
        cfg = self.config
        self.driver: Any = self._open_driver()
        self.synthesizer: Any = self._open_synthesizer()
        self.responder: Any = self._open_responder()
        self.learner = self._open_learner()
        from ..adapters.speech import SpeakingRates

        self.robot = Robot(
            self.learner,
            responder=self.responder,
            synthesizer=self.synthesizer,
            audio=self._sink() if self.synthesizer is not None else None,
            driver=self.driver,
            rates=None if cfg.rates is None else SpeakingRates(cfg.rates),
            closure=cfg.closure,
            min_turns=cfg.min_turns,
            rating=cfg.rating,
            observers=cfg.observers,
            composites=cfg.composites,
            vote_timeout=cfg.vote_timeout,
            persona=cfg.persona,
            fallback=cfg.fallback,
            gesture_limit=cfg.gesture_limit,
            transcripts=cfg.transcripts,
            context_source=self.context_source(),
            external_signals=self.external_signals,
        )
        self._stack.callback(self.robot.close)

    def context_source(self) -> ContextSource | None:
        """The robot's context source from ``[context]`` (None: context only from stdin)."""
        cfg = self.config
        sources: list[ContextSource] = []
        if self.operator is not None:
            sources.append(self.operator)
        if cfg.context_ask_direction:
            levels = cfg.context_spec.levels("ask_direction")
            sources.append(AskDirectionDetector(levels=(levels[0], levels[1])))
        return MergedContext(sources, cfg.context_spec) if sources else None

    def _open_driver(self) -> Any:
        cfg = self.config
        if cfg.robot_port is None:
            return None
        from ..adapters.sota import SotaDriver
        from ..errors import AdapterError

        try:
            driver = SotaDriver.open(
                cfg.robot_port,
                timeout=cfg.robot_timeout,
                retries=cfg.robot_retries,
                reconnect_delay=cfg.robot_reconnect_delay,
                max_reconnect_delay=max(10.0, cfg.robot_reconnect_delay),
            )
        except (AdapterError, InvalidArgumentError) as exc:
            raise ConfigError(f"{cfg.source}: [robot] port: cannot open the robot: {exc}") from None
        except (ValueError, TypeError, OSError):
            raise ConfigError(
                f"{cfg.source}: [robot] port: {cfg.robot_port!r} is not a serial port or a "
                "pyserial URL the driver can open (/dev/ttyUSB0, socket://host:port)"
            ) from None
        self._stack.callback(driver.close)
        return driver

    def _open_synthesizer(self) -> Any:
        cfg = self.config
        synthesizer: Any = None
        if cfg.speech_engine == "espeak":
            from ..adapters.espeak import EspeakTTS

            synthesizer = EspeakTTS(**cfg.speech_options)
        elif cfg.speech_engine == "google":
            from ..adapters.google_tts import GoogleTTS

            synthesizer = GoogleTTS(**cfg.speech_options)
        elif cfg.speech_engine == "openjtalk":
            from ..adapters.openjtalk import OpenJTalkTTS

            synthesizer = OpenJTalkTTS(**cfg.speech_options)
        if synthesizer is not None:
            self._stack.callback(synthesizer.close)
        return synthesizer

    def _sink(self) -> AudioSink | None:
        cfg = self.config
        if cfg.output == "wav":
            return WavDirectory(cfg.wav_dir)
        if cfg.output == "play":
            return CommandPlayer(cfg.player)
        return None

    def _open_responder(self) -> Any:
        cfg = self.config
        if cfg.responder_kind == "openai":
            from ..adapters.gpt import OpenAIResponder

            options = dict(cfg.responder_options)
            responder: Any = OpenAIResponder(options.pop("model"), **options)
        else:
            responder = cfg.persona.responder()
        self._stack.callback(responder.close)
        return responder

    def _open_learner(self) -> Learner:
        cfg = self.config
        if not cfg.store.parent.is_dir():
            # A typo in the path would otherwise start learning afresh, somewhere else.
            raise ConfigError(
                f"{cfg.source}: [store] path: the folder {str(cfg.store.parent)!r} does not "
                "exist; make it first (a new store is created only in an existing folder)"
            )
        policy = cfg.policy()
        self.resumed = cfg.store.exists()
        fleet: dict[str, Any] = {}
        if cfg.fleet_url is not None:  # a fleet member (extra 'fleet'), robot_id required
            fleet = {"fleet": cfg.fleet_url, "fleet_name": cfg.fleet_name}
        # Resuming with the configured policy checks that [policy] still describes the stored
        # one (InvalidStateError otherwise); the stored state, random generator included, wins.
        try:
            learner = Learner.open(
                cfg.store,
                policy,
                learn_from=cfg.learn_from,
                reward_timeout=cfg.reward_timeout,
                timeout_outcome=cfg.timeout_outcome,  # type: ignore[arg-type]
                robot_id=cfg.robot_id,
                replace_policy=cfg.replace_policy,
                **fleet,
            )
        except InvalidStateError:
            raise ConfigError(
                f"{cfg.source}: [policy]: does not describe the policy stored in {cfg.store} "
                f"({_differences(cfg.store, policy)}); restore those settings, or set "
                "replace = true in [policy] to go on with the new policy from now on"
            ) from None
        self._stack.callback(learner.close)
        return learner

    def listener(self) -> Any:
        """The hands-free listener of ``[camera]`` and ``[microphone]`` (None: neither).

        A camera gives the arrivals, departures and their context, with the
        microphone's utterances merged in; a microphone alone gives the words
        (an utterance opens an encounter, silence ends it). Closed with the
        deployment.
        """
        from ._perception import open_listener

        found = open_listener(self.config)
        if found is not None:
            self._stack.callback(found.close)
        return found

    def close(self) -> None:
        """Close the robot (its open encounter first), the adapters, then the learner."""
        self._stack.close()
