"""The whole field study offline: simulated visitors, the real loop, the emulated robot.

:class:`VisitorPopulation` draws visitors with the paper's context mix
(:data:`speechbandit.sim.DEFAULT_CONTEXT_MIX`). Each visitor's reaction to
the arm the robot chose follows the paper's per-arm rates under all three
rewards at once: the study's uniform-sampling rates, moved by its
significant GLM effects of context (:func:`speechbandit.sim.paper_contextual_environment`).
From the three draws (satisfied, closes the talk, keeps talking) the visitor
gets a script of lines to say and a 1-7 rating, so that R_c and R_t computed
from the transcript, and R_u from the rating, agree with the draws.

:func:`run_demo` serves such visitors with a real :class:`~speechbandit.robot.Robot`:
the ledger on disk, the template responder, espeak-ng writing WAV files (if
installed), and the Sota emulator on a pseudo-terminal driven by the real
serial driver. Ratings arrive late, while the next visitor is served, as
from the study's tablet.

With ``context=True`` (``speechbandit demo --context``) the robot learns
with :class:`~speechbandit.LogisticThompson` from each visitor's context:
a :class:`VisitorContext` source tells the robot, as the visitor approaches,
what a sensor or an operator could see (crowd, group, motivation), and an
:class:`~speechbandit.context.AskDirectionDetector` reads whether they ask
the way from their first words; the speech style is chosen then. The result
says which arm the learnt policy gives each context.

Examples
--------
>>> import numpy as np
>>> from speechbandit import SpeechArm
>>> population = VisitorPopulation(seed=3)
>>> visitor = population.arrive()
>>> sorted(visitor.context)
['ask_direction', 'crowd', 'group', 'motivation']
>>> reaction = visitor.react(SpeechArm("fast", "concise"))
>>> 1 <= reaction.rating <= 7
True
"""

from __future__ import annotations

import logging
import math
import shutil
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, Final, TextIO

import attrs
import numpy as np

from ..arms import SPEECH_ARMS, Arm
from ..checks import check_choice, check_flag, number
from ..context import PAPER_CONTEXT, AskDirectionDetector
from ..errors import InvalidArgumentError, MissingExtraError
from ..ledger import Learner, interactions
from ..paper import REWARDS, check_reward_name
from ..policies import ColdStart, LogisticThompson, ThompsonSampling, Uniform
from ..sim import DEFAULT_CONTEXT_MIX, paper_contextual_environment
from .audio import WavDirectory
from .persona import SOTA_PERSONA
from .robot import Robot

__all__ = [
    "CHAT_LINES",
    "CLOSING_LINES",
    "DIRECTION_LINES",
    "FOLLOW_UP_LINES",
    "DemoResult",
    "Reaction",
    "SimulatedVisitor",
    "VisitorContext",
    "VisitorPopulation",
    "CONDITIONS",
    "run_demo",
    "run_study",
    "summary",
    "summary_study",
]

logger = logging.getLogger("speechbandit.robot.demo")

#: What visitors who ask for directions say first.
DIRECTION_LINES: Final = (
    "Where are the toilets?",
    "Where can I buy sneakers?",
    "Is there a bookshop?",
    "Where is the nearest exit to the train?",
    "Where can I get a coffee?",
    "What is on the second floor?",
    "Where is the information desk?",
)
#: What the others say first.
CHAT_LINES: Final = (
    "Hello!",
    "Hi robot, what can you do?",
    "Are you a robot?",
    "What is your name?",
    "Hello there, nice to meet you.",
)
#: What a visitor who keeps talking says next (no closing phrase in any).
FOLLOW_UP_LINES: Final = (
    "How do I get there?",
    "What is on the third floor?",
    "Is there a restaurant?",
    "Where are the toilets?",
    "Okay, and where is the exit?",
)
#: How visitors close the talk.
CLOSING_LINES: Final = ("Thank you, bye!", "Thanks!", "Okay, thank you.", "Bye bye!", "See you!")


@attrs.frozen
class Reaction:
    """How one visitor reacts to an arm: the three outcomes, the rating and the lines."""

    satisfied: bool
    closes: bool
    engages: bool
    rating: int
    lines: tuple[str, ...]


@attrs.frozen
class SimulatedVisitor:
    """A visitor with a context (in the paper's coding) and a random generator of their own."""

    context: dict[str, Any]
    _population: VisitorPopulation = attrs.field(repr=False)
    _rng: np.random.Generator = attrs.field(repr=False)

    def probabilities(self, arm: Arm | str) -> dict[str, float]:
        """P(success) of ``arm`` for this visitor under R_u, R_c and R_t."""
        return self._population.probabilities(arm, self.context)

    def opening(self) -> str:
        """What the visitor says first (a route question if they ask the way)."""
        asks = self.context["ask_direction"] == "yes"
        return str(self._rng.choice(DIRECTION_LINES if asks else CHAT_LINES))

    def react(self, arm: Arm, *, spoke: str | None = None) -> Reaction:
        """Draw the visitor's reaction to ``arm``: outcomes, rating and script.

        ``spoke``: the visitor already said these first words (the robot chose
        its style on hearing them); the script then starts with them.
        """
        p = self.probabilities(arm)
        rng = self._rng
        satisfied = bool(rng.random() < p["R_u"])
        closes = bool(rng.random() < p["R_c"])
        engages = bool(rng.random() < p["R_t"])
        rating = int(rng.integers(6, 8) if satisfied else rng.integers(1, 6))
        asks = self.context["ask_direction"] == "yes"
        first = str(rng.choice(DIRECTION_LINES if asks else CHAT_LINES)) if spoke is None else spoke
        closing = str(rng.choice(CLOSING_LINES))
        lines: list[str]
        if spoke is not None:
            # The first words are said already (they told the robot whether the visitor asks
            # the way), so a visitor who closes without engaging makes a second turn too.
            lines = [first]
            if engages:
                lines.append(str(rng.choice(FOLLOW_UP_LINES)))
            if closes:
                lines.append(closing)
        elif engages:
            lines = [first, str(rng.choice(FOLLOW_UP_LINES))]
            if closes:
                lines.append(closing)
        elif closes:
            lines = [closing]  # thanks the robot for the greeting and walks on
        elif rng.random() < 0.5:
            lines = []  # never answers the greeting
        else:
            lines = [first]  # asks once and leaves before the robot is done
        return Reaction(satisfied, closes, engages, rating, tuple(lines))


class VisitorContext:
    """A :class:`~speechbandit.context.ContextSource` for simulated visitors.

    As a visitor approaches it tells what could be seen of them (``crowd``,
    ``group``, ``motivation``: an operator's or a sensor's view); whether
    they ask the way is left to an :class:`~speechbandit.context.AskDirectionDetector`
    listening to their first words. Set :attr:`visitor` before each one.

    Examples
    --------
    >>> source = VisitorContext()
    >>> source.context()
    {}
    >>> source.visitor = VisitorPopulation(seed=3).arrive()
    >>> sorted(source.context())
    ['crowd', 'group', 'motivation']
    """

    #: The variables the source tells (the rest is heard or unknown).
    SEEN: Final = ("crowd", "group", "motivation")

    def __init__(self) -> None:
        self.visitor: SimulatedVisitor | None = None

    def context(self, utterance: str | None = None) -> Mapping[str, object]:
        """What can be seen of the current visitor (nothing between visitors)."""
        if self.visitor is None:
            return {}
        return {k: v for k, v in self.visitor.context.items() if k in self.SEEN}


class VisitorPopulation:
    """Visitors of the paper's context mix, reacting at the paper's per-arm rates.

    Parameters
    ----------
    seed : int, optional
        Seeds every draw (contexts and reactions).
    source : {"uniform", "thompson"}
        Which of the paper's tables sets the per-arm rates (the unbiased
        uniform-sampling one by default).
    mix : mapping, optional
        Feature -> level -> share; :data:`DEFAULT_CONTEXT_MIX` by default.
    """

    def __init__(
        self,
        seed: int | None = None,
        *,
        source: str = "uniform",
        mix: Mapping[str, Mapping[Any, float]] | None = None,
    ) -> None:
        self.mix = DEFAULT_CONTEXT_MIX if mix is None else mix
        self._environments = {
            reward: paper_contextual_environment(reward, source, mix=self.mix) for reward in REWARDS
        }
        self._rng = np.random.default_rng(seed)
        self._cache: dict[tuple[str, tuple[Any, ...]], dict[str, float]] = {}

    def arrive(self) -> SimulatedVisitor:
        """The next visitor, with a context drawn from the mix."""
        raw: dict[str, Any] = {}
        for feature, shares in self.mix.items():
            levels = list(shares)
            raw[feature] = levels[int(self._rng.choice(len(levels), p=list(shares.values())))]
        context = {key: _paper_coding(value) for key, value in raw.items()}
        return SimulatedVisitor(context, self, np.random.default_rng(self._rng.integers(2**63)))

    def probabilities(self, arm: Arm | str, context: Mapping[str, Any]) -> dict[str, float]:
        """P(success) of ``arm`` under each reward for a visitor with ``context``."""
        name = arm if isinstance(arm, str) else arm.name
        raw = _raw_context(context, self.mix)
        key = (name, tuple(sorted((k, repr(v)) for k, v in raw.items())))
        cached = self._cache.get(key)
        if cached is None:
            cached = {r: env.probability(name, raw) for r, env in self._environments.items()}
            self._cache[key] = cached
        return dict(cached)


def _paper_coding(value: Any) -> Any:
    """The analysis' coding of a context level: booleans as yes/no."""
    if value is True:
        return "yes"
    if value is False:
        return "no"
    return value


def _raw_context(
    context: Mapping[str, Any], mix: Mapping[str, Mapping[Any, float]]
) -> dict[str, Any]:
    raw: dict[str, Any] = {}
    for feature, shares in mix.items():
        if feature not in context:
            raise InvalidArgumentError(f"the visitor's context lacks {feature!r}")
        value = context[feature]
        for level in shares:
            if _paper_coding(level) == value:
                raw[feature] = level
                break
        else:
            raise InvalidArgumentError(f"{feature}={value!r} is not a level of the mix")
    return raw


@attrs.frozen
class DemoResult:
    """What a demo run produced."""

    out: Path
    store: Path
    reward: str
    visitors: int
    #: Per reward signal, per arm: (n, successes) over every encounter.
    counts: dict[str, dict[str, tuple[int, int]]]
    #: The arm the learnt reward's posterior favours at the end.
    winner: str
    #: Per reward signal, the arm with the highest posterior mean (Beta(1, 1) prior).
    favoured: dict[str, str]
    wav_files: int
    problems: int
    seconds: float
    report: Path | None
    report_note: str | None
    #: With ``context=True``: per context seen ("crowd=no, group=single, ..."), the arm the
    #: learnt policy's predicted success favours and how many visitors had that context.
    context_arms: dict[str, tuple[str, int]] = attrs.field(factory=dict)


def _favoured(counts: Mapping[str, tuple[int, int]]) -> str:
    means = {arm: (1 + wins) / (2 + n) for arm, (n, wins) in counts.items()}
    return max(means, key=lambda arm: means[arm])


class _Progress:
    """A one-line progress bar on a terminal (silent otherwise)."""

    def __init__(self, stream: TextIO, total: int, label: str) -> None:
        self._stream = stream
        self._enabled = bool(getattr(stream, "isatty", lambda: False)())
        self._total = max(total, 1)
        self._label = label
        self._last = -1

    def __call__(self, done: int, note: str = "") -> None:
        if not self._enabled:
            return
        percent = int(100 * done / self._total)
        if percent == self._last and done != self._total:
            return
        self._last = percent
        filled = int(30 * done / self._total)
        bar = "#" * filled + "-" * (30 - filled)
        self._stream.write(f"\r{self._label} [{bar}] {done}/{self._total} {note:<12}")
        self._stream.flush()

    def close(self) -> None:
        if self._enabled and self._last >= 0:
            self._stream.write("\r" + " " * 80 + "\r")
            self._stream.flush()


#: The file a demo leaves in its output folder, so a later demo may replace that output.
DEMO_MARKER = ".speechbandit-demo"

#: The study's four conditions: learning from each reward, and the uniform baseline.
CONDITIONS: Final = ("R_u", "R_c", "R_t", "uniform")


def _check_arguments(reward: object, counts: Mapping[str, tuple[object, int]]) -> str:
    """The condition's name and every count checked (speechbandit.checks), before anything runs."""
    if reward != "uniform":
        reward = check_reward_name(reward)
    for name, (value, low) in counts.items():
        number(integer=True, low=low)(name, value)
    return str(reward)


def _prepare_folder(directory: Path) -> dict[str, Path]:
    """Clear an earlier demo's output in ``directory``; refuse a folder no demo wrote."""
    store = directory / "ledger.db"
    marker = directory / DEMO_MARKER
    transcripts = directory / "transcripts.jsonl"
    audio_dir = directory / "audio"
    # Only a folder an earlier demo wrote (it leaves the marker) is cleared:
    # never someone's deployment store or transcripts.
    leftovers = (store, transcripts, audio_dir, *(directory / c for c in CONDITIONS))
    if any(p.exists() for p in leftovers) and not marker.exists():
        raise InvalidArgumentError(
            f"{directory} holds a ledger, transcripts or audio that no demo wrote; "
            "choose another --out (the demo replaces only its own earlier output)"
        )
    directory.mkdir(parents=True, exist_ok=True)
    marker.write_text("written by speechbandit demo; its next run replaces this folder's output\n")
    for stale in (store, Path(f"{store}-wal"), Path(f"{store}-shm"), transcripts):
        stale.unlink(missing_ok=True)
    if audio_dir.exists():
        shutil.rmtree(audio_dir)
    return {"store": store, "transcripts": transcripts, "audio": audio_dir}


def _sink(speak: bool, audio_dir: Path) -> Any:
    """Where the speech goes: WAV files, or the speakers through aplay or sox's play."""
    if not speak:
        return WavDirectory(audio_dir)
    from .audio import CommandPlayer

    if shutil.which("aplay"):
        return CommandPlayer()
    if shutil.which("play"):
        return CommandPlayer(("play", "-q", "-t", "wav", "-"))
    raise InvalidArgumentError("speak=True needs an audio player: aplay (alsa-utils) or play (sox)")


def _policy(condition: str, seed: int, pulls_per_arm: int, context: bool = False) -> Any:
    if condition == "uniform":
        return Uniform(SPEECH_ARMS, seed=seed)
    inner: Any = (
        LogisticThompson(SPEECH_ARMS, PAPER_CONTEXT, seed=seed)
        if context
        else ThompsonSampling(SPEECH_ARMS, seed=seed)
    )
    return ColdStart(inner, pulls_per_arm=pulls_per_arm, seed=seed + 1)


def _label(context: Mapping[str, Any]) -> str:
    return ", ".join(f"{name}={context[name]}" for name in PAPER_CONTEXT.names if name in context)


def _context_arms(
    policy: Any, seen: Mapping[str, tuple[dict[str, Any], int]]
) -> dict[str, tuple[str, int]]:
    """Per context seen: the arm with the highest predicted success, and its visitors."""
    model = policy.policy if isinstance(policy, ColdStart) else policy
    if not isinstance(model, LogisticThompson):
        return {}
    found = {}
    for label, (context, count) in sorted(seen.items(), key=lambda item: -item[1][1]):
        chances = {arm.name: model.posterior(arm, context).probability for arm in SPEECH_ARMS}
        found[label] = (max(chances, key=lambda name: chances[name]), count)
    return found


def _serve_visitors(
    robot: Robot,
    population: VisitorPopulation,
    visitors: int,
    audio_encounters: int,
    bar: _Progress,
    robot_hook: Callable[[Robot, int], None] | None,
    source: VisitorContext | None = None,
    seen: dict[str, tuple[dict[str, Any], int]] | None = None,
    arrivals: Iterator[SimulatedVisitor] | None = None,
) -> int:
    """Each visitor meets the real loop; their rating arrives while the next one is served.

    With a ``source`` the robot learns the visitor's context from it (and from
    the first words): the style is chosen when the visitor speaks. With
    ``arrivals`` (a camera's) the visitors come from there, at most ``visitors``.
    Returns the visitors served.
    """
    late: list[tuple[str, int]] = []
    served = 0
    for index in range(visitors):
        if robot_hook is not None:
            robot_hook(robot, index)
        arrived = population.arrive() if arrivals is None else next(arrivals, None)
        if arrived is None:
            break
        visitor = arrived
        served += 1
        speak_now = audio_encounters < 0 or index < audio_encounters
        if source is not None:
            source.visitor = visitor
        with robot.begin(None if source else visitor.context, speak=speak_now) as encounter:
            # The tablet's rating of the previous visitor arrives now.
            for decision_id, rating in late:
                robot.rate(decision_id, rating)
            late.clear()
            if source is None:
                reaction = visitor.react(encounter.arm)
                encounter.greet()
                lines = reaction.lines
            else:
                encounter.greet()  # concise until the style is chosen
                opening = visitor.opening()
                encounter.hear(opening)  # the style is chosen on hearing it
                reaction = visitor.react(encounter.arm, spoke=opening)
                lines = reaction.lines[1:]
            for line in lines:
                encounter.hear(line)
        if source is not None:
            source.visitor = None
        if seen is not None:
            label = _label(encounter.context)
            seen[label] = (encounter.context, seen.get(label, ({}, 0))[1] + 1)
        late.append((encounter.decision_id, reaction.rating))
        bar(index + 1, encounter.arm.name)
    for decision_id, rating in late:
        robot.rate(decision_id, rating)
    return served


def _camera_arrivals(listener: Any, population: VisitorPopulation) -> Iterator[SimulatedVisitor]:
    """A simulated visitor per Arrival of ``listener``, with the group and crowd it saw."""
    from .listener import Arrival, EndOfInput

    with listener:
        while True:
            event = listener.listen(None)
            if isinstance(event, EndOfInput):
                return
            if isinstance(event, Arrival):
                visitor = population.arrive()
                yield attrs.evolve(visitor, context={**visitor.context, **event.context})


def _tally(store: Path) -> dict[str, dict[str, tuple[int, int]]]:
    """Per reward signal, per arm: (encounters, successes), from the ledger."""
    rows = interactions(store)
    counts: dict[str, dict[str, tuple[int, int]]] = {}
    for signal in REWARDS:
        table: dict[str, list[int]] = {arm.name: [0, 0] for arm in SPEECH_ARMS}
        for row in rows:
            outcome = row.get(signal)
            if outcome is not None:
                table[row["arm"]][0] += 1
                table[row["arm"]][1] += int(outcome)
        counts[signal] = {arm: (n, wins) for arm, (n, wins) in table.items()}
    return counts


def _write_report(
    store: Path, directory: Path, seed: int, n_bootstrap: int
) -> tuple[Path | None, str | None]:
    try:
        from ..analysis import read_interactions, write_report

        write_report(
            read_interactions(store), directory / "report", seed=seed, n_bootstrap=n_bootstrap
        )
    except MissingExtraError as exc:
        return None, f"no report: {exc}"
    return directory / "report", None


def run_demo(
    out: str | Path = "speechbandit-demo",
    *,
    reward: str = "R_u",
    visitors: int = 480,
    seed: int = 1,
    pulls_per_arm: int = 5,
    audio_encounters: int = 12,
    speak: bool = False,
    report: bool = True,
    n_bootstrap: int = 500,
    progress: TextIO | None = None,
    robot_hook: Callable[[Robot, int], None] | None = None,
    context: bool = False,
    camera: str | Path | None = None,
) -> DemoResult:
    """Run one condition of the field study offline; write its ledger, WAVs and report in ``out``.

    Parameters
    ----------
    out : path
        The directory (created; a store left by an earlier run is replaced).
    reward : {"R_u", "R_c", "R_t", "uniform"}
        The reward the policy learns from (the other two are recorded beside it),
        or ``"uniform"``: the study's baseline, every arm equally likely.
        :func:`run_study` runs all four.
    visitors : int
        Encounters, cold start included (the study: 480 per condition).
    seed : int
        Seeds the visitors, the policy and the report's bootstrap.
    pulls_per_arm : int
        The cold start: each arm this many times, in random order.
    audio_encounters : int
        Synthesize the robot's turns of the first this many encounters with
        espeak-ng (-1: all); skipped if espeak-ng is not installed.
    speak : bool
        Play that speech on the speakers (``aplay``) instead of writing WAV files.
    report : bool
        Write the analysis report (extras ``analysis`` and ``plot``) under ``out/report``.
    n_bootstrap : int
        Bootstrap replicates of the report's intervals.
    progress : text stream, optional
        Where the progress bar goes (only shown on a terminal).
    robot_hook : callable, optional
        Called with the robot and the encounter's index before each visitor
        (tests use it to break adapters mid-run).
    context : bool
        Learn from the visitors' context with :class:`~speechbandit.LogisticThompson`
        (after the same cold start): a :class:`VisitorContext` tells the robot
        what can be seen of each visitor and an
        :class:`~speechbandit.context.AskDirectionDetector` hears whether they
        ask the way; the style is chosen on the visitor's first words, so every
        visitor speaks first. :attr:`DemoResult.context_arms` says which arm
        the learnt policy gives each context.
    camera : path, optional
        A video file (or stream URL): the visitors are the people who come
        near in it (:class:`~speechbandit.perception.CameraListener`, extra
        ``camera``), each with the ``group`` and ``crowd`` its frames show
        (the rest of their context is drawn), at most ``visitors`` of them.
    """
    condition = _check_arguments(
        reward,
        {
            "visitors": (visitors, 1),
            "seed": (seed, 0),
            "pulls_per_arm": (pulls_per_arm, 0),
            "audio_encounters": (audio_encounters, -1),
            "n_bootstrap": (n_bootstrap, 1),
        },
    )
    check_flag("context", context)
    from ..adapters.espeak import EspeakTTS
    from ..adapters.sota import SotaDriver, SotaEmulator
    from .config import MergedContext

    started = time.perf_counter()
    directory = Path(out)
    sink_probe = _sink(speak, directory / "audio")  # refuse a missing player before writing
    watching: Any = None
    if camera is not None:  # a missing video or OpenCV is refused before anything is written
        from ..perception import CameraListener

        watching = CameraListener(camera)
    paths = _prepare_folder(directory)
    population = VisitorPopulation(seed)
    arrivals = None if watching is None else _camera_arrivals(watching, population)
    synthesizer = EspeakTTS() if shutil.which("espeak-ng") else None
    if synthesizer is None:
        logger.warning("espeak-ng is not installed: the demo runs without speech")
    bar = _Progress(
        progress or sys.stderr, visitors, f"demo {condition}{' --context' if context else ''}"
    )
    source = VisitorContext() if context else None
    seen: dict[str, tuple[dict[str, Any], int]] = {}
    learn_from = "R_u" if condition == "uniform" else condition
    with (
        SotaEmulator.on_pty(seed=seed) as emulator,
        SotaDriver.open(emulator.port, reconnect_delay=0.05, max_reconnect_delay=0.5) as driver,
        Learner.open(
            paths["store"],
            _policy(condition, seed, pulls_per_arm, context),
            learn_from=learn_from,
            robot_id="sota-demo",
        ) as learner,
        Robot(
            learner,
            persona=SOTA_PERSONA,
            synthesizer=synthesizer,
            audio=sink_probe if synthesizer is not None else None,
            driver=driver,
            transcripts=paths["transcripts"],
            context_source=None
            if source is None
            else MergedContext([source, AskDirectionDetector()], PAPER_CONTEXT),
        ) as robot,
    ):
        try:
            visitors = _serve_visitors(
                robot,
                population,
                visitors,
                audio_encounters,
                bar,
                robot_hook,
                source,
                seen,
                arrivals,
            )
            problems = robot.status().problems
        finally:
            bar.close()
        context_arms = _context_arms(learner.policy, seen) if context else {}
    counts = _tally(paths["store"])
    favoured = {signal: _favoured(counts[signal]) for signal in REWARDS}
    report_dir, note = (
        _write_report(paths["store"], directory, seed, n_bootstrap) if report else (None, None)
    )
    audio_dir = paths["audio"]
    wavs = len(list(audio_dir.glob("*.wav"))) if audio_dir.exists() else 0
    return DemoResult(
        out=directory,
        store=paths["store"],
        reward=condition,
        visitors=visitors,
        counts=counts,
        winner=favoured[learn_from],
        favoured=favoured,
        wav_files=wavs,
        problems=problems,
        seconds=time.perf_counter() - started,
        report=report_dir,
        report_note=note,
        context_arms=context_arms,
    )


def run_study(
    out: str | Path = "speechbandit-demo",
    *,
    conditions: tuple[str, ...] = CONDITIONS,
    progress: TextIO | None = None,
    **options: Any,
) -> dict[str, DemoResult]:
    """Run every condition of the study through the real loop, one ledger each, under ``out``.

    ``out/R_u/ledger.db``, ``out/R_c/ledger.db``, ``out/R_t/ledger.db`` and
    ``out/uniform/ledger.db`` (each with its transcripts, audio and report),
    in the ledger's standard format: the interaction table's ``condition``
    column says which condition each row is. ``options`` are
    :func:`run_demo`'s (the same seed for every condition).
    """
    if isinstance(conditions, str) or not conditions:
        raise InvalidArgumentError(f"'conditions' must name some of {', '.join(CONDITIONS)}")
    for condition in conditions:
        check_choice("conditions", condition, CONDITIONS)
    directory = Path(out)
    if (
        any((directory / name).exists() for name in ("ledger.db", *CONDITIONS))
        and not (directory / DEMO_MARKER).exists()
    ):
        raise InvalidArgumentError(
            f"{directory} holds output that no demo wrote; choose another --out"
        )
    directory.mkdir(parents=True, exist_ok=True)
    (directory / DEMO_MARKER).write_text("written by speechbandit demo --reward all\n")
    results = {}
    for condition in conditions:
        results[condition] = run_demo(
            directory / condition, reward=condition, progress=progress, **options
        )
    return results


def summary(result: DemoResult) -> str:
    """A short account of a demo run: who won, and what the other rewards favoured."""
    uniform = result.reward == "uniform"
    how = "choosing uniformly (the baseline)" if uniform else f"learning from {result.reward}"
    if result.context_arms:
        how += " and the visitors' context (logistic Thompson sampling)"
    lines = [f"{result.visitors} simulated visitors, {how}, in {result.seconds:.1f} s"]
    learnt = result.counts["R_u" if uniform else result.reward]
    if not uniform:
        share = learnt[result.winner][0] / max(result.visitors, 1)
        lines.append(
            f"winner: {result.winner} (chosen for {100 * share:.0f}% of visitors; "
            + ", ".join(
                f"{arm} {n}" for arm, (n, _) in sorted(learnt.items(), key=lambda item: -item[1][0])
            )
            + ")"
        )
    for signal in REWARDS:
        n_total = sum(n for n, _ in result.counts[signal].values())
        wins = sum(w for _, w in result.counts[signal].values())
        rate = wins / n_total if n_total else math.nan
        role = "learnt" if signal == result.reward else "recorded"
        lines.append(
            f"  {signal} ({role}): success {100 * rate:.0f}%, its posterior favours "
            f"{result.favoured[signal]}"
        )
    if result.context_arms:
        shown = list(result.context_arms.items())[:8]
        lines.append("learnt policy per context (the arm it favours; visitors with that context):")
        lines.extend(f"  {label}: {arm} ({count})" for label, (arm, count) in shown)
        if len(result.context_arms) > len(shown):
            lines.append(f"  ... and {len(result.context_arms) - len(shown)} rarer contexts")
    lines.append(f"ledger: {result.store}")
    if result.wav_files:
        lines.append(f"speech: {result.wav_files} WAV files in {result.out / 'audio'}")
    if result.report is not None:
        lines.append(f"report: {result.report / 'report.md'} (descriptive.csv, figures)")
    elif result.report_note:
        lines.append(result.report_note)
    if result.problems:
        lines.append(f"adapter problems: {result.problems} (see the log)")
    return "\n".join(lines)


def summary_study(results: Mapping[str, DemoResult]) -> str:
    """One block per condition of :func:`run_study`, and where the ledgers are."""
    blocks = [f"== {condition}\n{summary(result)}" for condition, result in results.items()]
    ledgers = ", ".join(str(result.store) for result in results.values())
    return "\n\n".join(blocks) + f"\n\nledgers, one per condition: {ledgers}"
