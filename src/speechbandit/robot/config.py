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

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import attrs

from .._toml import parse_toml
from ..arms import Arm
from ..context import PAPER_CONTEXT, ContextSource, ContextSpec
from ..ledger import STORE_SUFFIXES
from ..policies import ColdStart, policy_kinds
from ..policies._registry import init_parameters, policy_tags
from ..rewards import (
    CompositeReward,
    ConversationClosure,
    GradedRating,
    MajorityVote,
    MinTurns,
    UserRating,
)
from ._toml_sections import (
    CONTEXTUAL_KINDS,
    POLICY_KINDS,
    _check_layout,
    _context,
    _fleet,
    _japanese_speech,
    _learn_from,
    _perception,
    _persona,
    _policy,
    _Reader,
    _responder,
    _rewards,
    _robot,
    _silence,
    _speech,
    _store,
)
from ._toml_sections import RATE_LEVELS as RATE_LEVELS
from ._toml_sections import REWARD_ORIGINS as REWARD_ORIGINS
from ._toml_sections import SPEECH_ENGINES as SPEECH_ENGINES
from .deployment import Deployment, MergedContext
from .errors import ConfigError
from .persona import Persona
from .robot import SilenceTimeouts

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
