"""The opened deployment of a ``robot.toml``: its learner, adapters, robot and listener.

:meth:`~speechbandit.robot.config.RobotConfig.open` returns a :class:`Deployment`;
:class:`MergedContext` merges its context sources. Both are re-exported by
:mod:`speechbandit.robot.config`.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..closable import Closable
from ..context import PAPER_CONTEXT, AskDirectionDetector, ContextSource, ContextSpec
from ..errors import InvalidArgumentError, InvalidStateError
from ..ledger import Learner
from .audio import AudioSink, CommandPlayer, WavDirectory
from .errors import ConfigError
from .robot import Robot

if TYPE_CHECKING:
    from .config import RobotConfig

__all__ = ["Deployment", "MergedContext"]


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
