"""``robot.toml``: the learner, adapters and rewards of a deployment, checked key by key.

:func:`load_config` reads and validates the file (every error names the key
and the problem, e.g. ``robot.toml: [speech] engine: must be one of espeak,
google, none; got 'espek'``); :meth:`RobotConfig.open` opens the ledger
(creating or resuming the store), the adapters and the :class:`~speechbandit.robot.Robot`.
Relative paths are relative to the file's directory. The format is in
docs/robot.md.

Examples
--------
>>> cfg = parse_config({"store": {"path": "mall.db"}}, base=".")
>>> cfg.learn_from, cfg.speech_engine, cfg.responder_kind, cfg.robot_port
('R_u', 'espeak', 'template', None)
>>> parse_config({"store": {"path": "a.db", "learn_from": "R_x"}}, base=".")  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
speechbandit.robot.config.ConfigError: robot.toml: [store] learn_from: must be one of R_u, ...
"""

from __future__ import annotations

import contextlib
import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import attrs

from ..arms import SPEECH_ARMS, Arm, find_arm
from ..errors import InvalidArgumentError
from ..ledger import Learner, PolicyMismatchError
from ..policies import ColdStart, ThompsonSampling
from ..rewards import CLOSING_PHRASES, ConversationClosure, MajorityVote, MinTurns, UserRating
from .audio import AudioSink, CommandPlayer, WavDirectory
from .errors import ConfigError
from .robot import DEFAULT_GREETINGS, Robot

__all__ = ["ConfigError", "Deployment", "RobotConfig", "load_config", "parse_config"]

_SECTIONS: Final = {
    "store": {"path", "learn_from", "reward_timeout", "timeout_outcome", "robot_id", "transcripts"},
    "policy": {"cold_start", "forgetting", "seed", "arms", "replace"},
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
        "min_turns",
        "rating",
        "rating_scale",
        "rating_threshold",
        "observers",
        "vote_timeout",
    },
    "input": {"kind", "silence_timeout"},
    "greetings": None,  # verbosity -> text, any keys
}
_OBSERVER_KEYS: Final = {"signal", "voters", "tie", "names"}


class _Reader:
    def __init__(self, data: Mapping[str, Any], name: str) -> None:
        self.data = data
        self.name = name

    def fail(self, section: str, key: str, problem: str) -> ConfigError:
        where = f"[{section}] {key}" if key else f"[{section}]"
        return ConfigError(f"{self.name}: {where}: {problem}")

    def table(self, section: str) -> Mapping[str, Any]:
        value = self.data.get(section, {})
        if not isinstance(value, Mapping):
            raise ConfigError(f"{self.name}: {section}: must be a table ([{section}])")
        return value

    def get(
        self,
        section: str,
        key: str,
        kind: type | tuple[type, ...],
        default: Any,
        *,
        choices: tuple[Any, ...] | None = None,
        low: float | None = None,
        high: float | None = None,
    ) -> Any:
        table = self.table(section)
        if key not in table:
            return default
        value = table[key]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if isinstance(value, bool) and bool not in kinds:
            ok = False
        else:
            ok = isinstance(value, kinds)
        if not ok:
            names = " or ".join(k.__name__ for k in kinds).replace("str", "a string")
            raise self.fail(section, key, f"must be {names}, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(
                section, key, f"must be one of {', '.join(map(str, choices))}; got {value!r}"
            )
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise self.fail(section, key, f"must be a finite number, got {value!r}")
            if low is not None and value < low:
                raise self.fail(section, key, f"must be >= {low:g}, got {value!r}")
            if high is not None and value > high:
                raise self.fail(section, key, f"must be <= {high:g}, got {value!r}")
        return value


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
    cold_start: int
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
    rating: UserRating | None
    observers: tuple[MajorityVote, ...]
    vote_timeout: float | None
    silence_timeout: float
    greetings: dict[str, str]

    def open(self) -> Deployment:
        """Open the store (creating or resuming it), the adapters and the robot."""
        return Deployment(self)


def parse_config(
    data: Mapping[str, Any], *, base: str | os.PathLike[str], name: str = "robot.toml"
) -> RobotConfig:
    """Check a parsed TOML document; relative paths are taken from ``base``."""
    r = _Reader(data, name)
    for section in data:
        if section not in _SECTIONS:
            raise ConfigError(
                f"{name}: [{section}]: unknown section; the sections are {', '.join(_SECTIONS)}"
            )
        allowed = _SECTIONS[section]
        table = r.table(section)
        if allowed is not None:
            for key in table:
                if key not in allowed:
                    raise r.fail(
                        section, key, f"unknown key; [{section}] takes {', '.join(sorted(allowed))}"
                    )
    root = Path(base)

    def path(section: str, key: str, default: str | None) -> Path | None:
        value = r.get(section, key, str, default)
        if value is None:
            return None
        if not value.strip():
            raise r.fail(section, key, "must be a non-empty path")
        found = Path(value).expanduser()
        return found if found.is_absolute() else root / found

    if "path" not in r.table("store"):
        raise r.fail("store", "path", "is required (the ledger store, *.db or *.jsonl)")
    store = path("store", "path", None)
    assert store is not None
    if store.suffix not in (".db", ".jsonl"):
        raise r.fail("store", "path", f"must end in .db or .jsonl, got {store.name!r}")

    # rewards
    closure: ConversationClosure | None = None
    if r.get("rewards", "closure", bool, True):
        phrases = r.get("rewards", "closing_phrases", list, list(CLOSING_PHRASES))
        try:
            closure = ConversationClosure(phrases)
        except InvalidArgumentError as exc:
            raise r.fail("rewards", "closing_phrases", str(exc)) from None
    turns = r.get("rewards", "min_turns", int, 2, low=0)
    min_turns = MinTurns(turns) if turns else None
    rating: UserRating | None = None
    if r.get("rewards", "rating", bool, True):
        scale = r.get("rewards", "rating_scale", int, 7, low=2)
        threshold = r.get("rewards", "rating_threshold", int, 6, low=1, high=scale)
        rating = UserRating(scale, threshold)
    observers: list[MajorityVote] = []
    raw_observers = r.get("rewards", "observers", list, [])
    for position, entry in enumerate(raw_observers):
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
        try:
            observers.append(
                MajorityVote(
                    entry.get("voters", 3),
                    signal=entry["signal"],
                    tie=entry.get("tie", "no_reward"),
                    observers=entry.get("names"),
                )
            )
        except (InvalidArgumentError, TypeError) as exc:
            raise r.fail("rewards", key, str(exc)) from None
    signals = [s.signal for s in observers]
    if closure is not None and closure.signal in signals:
        raise r.fail(
            "rewards",
            "observers",
            "R_c comes from observers: set closure = false to not also "
            "compute it from the transcript",
        )
    if min_turns is not None and min_turns.signal in signals:
        raise r.fail(
            "rewards",
            "observers",
            "R_t comes from observers: set min_turns = 0 to not also compute it from the turn log",
        )
    vote_timeout = r.get("rewards", "vote_timeout", (int, float), None, low=0.001)

    known = ["R_u", "R_c", "R_t", *signals]
    learn_from = r.get("store", "learn_from", str, "R_u")
    if learn_from not in known:
        raise r.fail(
            "store",
            "learn_from",
            f"must be one of R_u, R_c, R_t or an observed signal; got {learn_from!r}",
        )
    sources = {
        "R_u": rating is not None,
        "R_c": closure is not None,
        "R_t": min_turns is not None,
    }
    if learn_from in sources and not sources[learn_from] and learn_from not in signals:
        raise r.fail(
            "store", "learn_from", f"{learn_from} has no source: it is turned off in [rewards]"
        )
    timeout = r.get("store", "reward_timeout", (int, float), None, low=0.001)

    # policy
    arm_names = r.get("policy", "arms", list, [arm.name for arm in SPEECH_ARMS])
    arms: list[Arm] = []
    for arm_name in arm_names:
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

    # speech
    engine = r.get("speech", "engine", str, "espeak", choices=("espeak", "google", "none"))
    options: dict[str, Any] = {}
    if engine == "espeak":
        options["voice"] = r.get("speech", "voice", str, "en")
        options["words_per_minute"] = r.get(
            "speech", "words_per_minute", int, 175, low=40, high=225
        )
    elif engine == "google":
        for key in ("language_code", "voice_name"):
            value = r.get("speech", key, str, None)
            if value is not None:
                options[key] = value
        credentials = path("speech", "credentials_file", None)
        if credentials is not None:
            options["credentials_file"] = credentials
    rates = r.get("speech", "rates", dict, None)
    if rates is not None:
        from ..adapters.speech import SpeakingRates

        try:
            SpeakingRates(rates)
        except InvalidArgumentError as exc:
            raise r.fail("speech", "rates", str(exc)) from None
    player = r.get("speech", "player", list, ["aplay", "-q", "-"])
    if not player or not all(isinstance(p, str) and p for p in player):
        raise r.fail("speech", "player", "must be a non-empty list of strings")

    # responder
    kind = r.get("responder", "kind", str, "template", choices=("template", "openai"))
    responder_options: dict[str, Any] = {}
    if kind == "openai":
        model = r.get("responder", "model", str, None)
        if not model:
            raise r.fail("responder", "model", "is required for kind = 'openai'")
        responder_options["model"] = model
        for key, typ in (("base_url", str), ("api", str), ("language", str)):
            value = r.get("responder", key, typ, None)
            if value is not None:
                responder_options[key] = value
        responder_options["timeout"] = r.get("responder", "timeout", (int, float), 20.0, low=0.001)
        responder_options["max_retries"] = r.get("responder", "max_retries", int, 2, low=0, high=10)

    greetings = dict(DEFAULT_GREETINGS)
    for level, text in r.table("greetings").items():
        if not isinstance(text, str) or not text.strip():
            raise r.fail("greetings", level, f"must be a non-empty string, got {text!r}")
        greetings[level] = text

    config = RobotConfig(
        source=name,
        store=store,
        transcripts=path("store", "transcripts", None),
        learn_from=learn_from,
        reward_timeout=None if timeout is None else float(timeout),
        timeout_outcome=r.get(
            "store", "timeout_outcome", str, "no_reward", choices=("no_reward", "failure")
        ),
        robot_id=r.get("store", "robot_id", str, None),
        cold_start=r.get("policy", "cold_start", int, 5, low=0),
        replace_policy=r.get("policy", "replace", bool, False),
        forgetting=float(r.get("policy", "forgetting", (int, float), 1.0, low=0.0, high=1.0)),
        seed=r.get("policy", "seed", int, None, low=0),
        arms=tuple(arms),
        robot_port=r.get("robot", "port", str, None),
        robot_timeout=float(r.get("robot", "timeout", (int, float), 0.25, low=0.001)),
        robot_retries=r.get("robot", "retries", int, 2, low=0, high=100),
        robot_reconnect_delay=float(
            r.get("robot", "reconnect_delay", (int, float), 0.5, low=0.001)
        ),
        gesture_limit=r.get("robot", "gesture_limit", int, 3, low=1),
        speech_engine=engine,
        speech_options=options,
        rates=None if rates is None else {str(k): float(v) for k, v in rates.items()},
        output=r.get("speech", "output", str, "wav", choices=("wav", "play", "none")),
        wav_dir=path("speech", "wav_dir", "audio") or root / "audio",
        player=tuple(player),
        responder_kind=kind,
        responder_options=responder_options,
        fallback=r.get("responder", "fallback", str, "Sorry, I cannot answer that right now."),
        closure=closure,
        min_turns=min_turns,
        rating=rating,
        observers=tuple(observers),
        vote_timeout=None if vote_timeout is None else float(vote_timeout),
        silence_timeout=float(r.get("input", "silence_timeout", (int, float), 20.0, low=0.01)),
        greetings=greetings,
    )
    r.get("input", "kind", str, "stdin", choices=("stdin",))
    if config.forgetting <= 0:
        raise r.fail("policy", "forgetting", "must be in (0, 1]")
    return config


def load_config(path: str | os.PathLike[str]) -> RobotConfig:
    """Read and check a ``robot.toml``; :class:`ConfigError` names the key and the problem."""
    file = Path(path)
    try:
        with file.open("rb") as handle:
            data = tomllib.load(handle)
    except FileNotFoundError:
        raise ConfigError(f"{file}: no such file") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: not valid TOML: {exc}") from None
    return parse_config(data, base=file.resolve().parent, name=str(file))


def _differences(store: Path, policy: ColdStart) -> str:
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
    names = {"pulls_per_arm": "cold_start"}
    changes = [
        f"{names.get(key, key)}: stored {flat_old.get(key)!r}, configured {flat_new.get(key)!r}"
        for key in sorted(set(flat_old) | set(flat_new))
        if key != "arms" and flat_old.get(key) != flat_new.get(key)
    ]
    if flat_old.get("arms") != flat_new.get("arms"):
        changes.append("arms differ")
    return "; ".join(changes) or f"stored {old.get('policy')}"


class Deployment:
    """The opened learner, adapters and robot of a :class:`RobotConfig`; close it when done.

    Opening resumes the store if it exists (the stored policy wins, its
    state included), so a restart continues where the robot stopped.
    """

    def __init__(self, config: RobotConfig) -> None:
        self.config = config
        self._stack = contextlib.ExitStack()
        try:
            self._open()
        except BaseException:
            self._stack.close()
            raise

    def _open(self) -> None:
        cfg = self.config
        policy = ColdStart(
            ThompsonSampling(cfg.arms, forgetting=cfg.forgetting, seed=cfg.seed),
            pulls_per_arm=cfg.cold_start,
            seed=None if cfg.seed is None else cfg.seed + 1,
        )
        self.driver: Any = None
        if cfg.robot_port is not None:
            from ..adapters.sota import SotaDriver

            self.driver = SotaDriver.open(
                cfg.robot_port,
                timeout=cfg.robot_timeout,
                retries=cfg.robot_retries,
                reconnect_delay=cfg.robot_reconnect_delay,
                max_reconnect_delay=max(10.0, cfg.robot_reconnect_delay),
            )
            self._stack.callback(self.driver.close)
        self.synthesizer: Any = None
        if cfg.speech_engine == "espeak":
            from ..adapters.espeak import EspeakTTS

            self.synthesizer = EspeakTTS(**cfg.speech_options)
        elif cfg.speech_engine == "google":
            from ..adapters.google_tts import GoogleTTS

            self.synthesizer = GoogleTTS(**cfg.speech_options)
        if self.synthesizer is not None:
            self._stack.callback(self.synthesizer.close)
        sink: AudioSink | None = None
        if cfg.output == "wav":
            sink = WavDirectory(cfg.wav_dir)
        elif cfg.output == "play":
            sink = CommandPlayer(cfg.player)
        if cfg.responder_kind == "openai":
            from ..adapters.gpt import OpenAIResponder

            options = dict(cfg.responder_options)
            self.responder: Any = OpenAIResponder(options.pop("model"), **options)
        else:
            from ..adapters.gpt import TemplateResponder

            self.responder = TemplateResponder()
        self._stack.callback(self.responder.close)
        # The store last: a robot or engine that cannot start leaves no store behind.
        if not cfg.store.parent.is_dir():
            # A typo in the path would otherwise start learning afresh, somewhere else.
            raise ConfigError(
                f"[store] path: the folder {str(cfg.store.parent)!r} does not exist; "
                "make it first (a new store is created only in an existing folder)"
            )
        resuming = cfg.store.exists()
        # Resuming with the configured policy checks that [policy] still describes the stored
        # one (PolicyMismatchError otherwise); the stored state, random generator included, wins.
        try:
            self.learner = Learner.open(
                cfg.store,
                policy,
                learn_from=cfg.learn_from,
                reward_timeout=cfg.reward_timeout,
                timeout_outcome=cfg.timeout_outcome,  # type: ignore[arg-type]
                robot_id=cfg.robot_id,
                replace_policy=cfg.replace_policy,
            )
        except PolicyMismatchError:
            raise ConfigError(
                f"{cfg.source}: [policy]: does not describe the policy stored in {cfg.store} "
                f"({_differences(cfg.store, policy)}); restore those settings, or set "
                "replace = true in [policy] to go on with the new policy from now on"
            ) from None
        self.resumed = resuming
        self._stack.callback(self.learner.close)
        from ..adapters.speech import SpeakingRates

        self.robot = Robot(
            self.learner,
            responder=self.responder,
            synthesizer=self.synthesizer,
            audio=sink,
            driver=self.driver,
            rates=None if cfg.rates is None else SpeakingRates(cfg.rates),
            closure=cfg.closure,
            min_turns=cfg.min_turns,
            rating=cfg.rating,
            observers=cfg.observers,
            vote_timeout=cfg.vote_timeout,
            greetings=cfg.greetings,
            fallback=cfg.fallback,
            gesture_limit=cfg.gesture_limit,
            transcripts=cfg.transcripts,
        )
        self._stack.callback(self.robot.close)

    def close(self) -> None:
        """Close the robot (its open encounter first), the adapters, then the learner."""
        self._stack.close()

    def __enter__(self) -> Deployment:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
