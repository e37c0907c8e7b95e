"""Laws for reward sources and for the adapters the robot loop drives.

What the loop relies on: a reward source scores an interaction with a number
in [0, 1] or :data:`~speechbandit.NO_REWARD`, always the same for the same
interaction, and refuses what it cannot score with a speechbandit error; a
synthesizer honours the speaking rate; a responder answers at every
verbosity; a driver checks its commands; every backend failure is an
:class:`~speechbandit.AdapterError`; ``close`` is idempotent and final
(later calls raise a :class:`~speechbandit.errors.ClosedError`).
Run them against real backends: espeak-ng, the Sota emulator on a pty, the
template responder, or your own.
"""

from __future__ import annotations

import copy
import math
import numbers
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from typing import Any

from hypothesis import Phase, given
from hypothesis import settings as Settings
from hypothesis import strategies as st

from ..errors import AdapterError, ClosedError, InvalidArgumentError, SpeechBanditError
from ..protocols import NO_REWARD, RewardSource
from .errors import ConformanceError
from .report import ConformanceReport, LawResult, Skip, run_law

__all__ = [
    "DRIVER_LAWS",
    "RESPONDER_LAWS",
    "REWARD_SOURCE_LAWS",
    "SYNTHESIZER_LAWS",
    "check_driver",
    "check_responder",
    "check_reward_source",
    "check_synthesizer",
]


def _finish(subject: str, results: list[LawResult], raise_on_failure: bool) -> ConformanceReport:
    report = ConformanceReport(subject, tuple(results))
    if raise_on_failure and not report.ok:
        raise ConformanceError(report)
    return report


def _refuses(call: Callable[[], object], error: type[BaseException], what: str) -> None:
    try:
        call()
    except error as exc:
        assert str(exc), f"{what}: {type(exc).__name__} without a message"
    except Exception as exc:
        raise AssertionError(
            f"{what} raised {type(exc).__name__}: {exc}, not {error.__name__}"
        ) from exc
    else:
        raise AssertionError(f"{what} was accepted, not refused with {error.__name__}")


def _close_law(make: Callable[[], Any], use: Callable[[Any], object]) -> None:
    subject = make()
    result = subject.__enter__()
    assert result is subject, "__enter__ returns the object itself"
    subject.__exit__(None, None, None)
    subject.close()  # a second close is harmless
    subject.close()
    _refuses(lambda: use(subject), ClosedError, "a call after close")


# -- reward sources ------------------------------------------------------------

REWARD_SOURCE_LAWS: tuple[str, ...] = (
    "is a reward source",
    "rewards are in [0, 1] or NO_REWARD",
    "rewards are deterministic",
    "malformed observations are refused and change nothing",
)


def _observations(observations: Any) -> st.SearchStrategy[Any]:
    if isinstance(observations, st.SearchStrategy):
        return observations
    values = list(observations)
    if not values:
        raise InvalidArgumentError("observations must hold at least one observation")
    return st.sampled_from(values)


def check_reward_source(
    source: Any,
    observations: Iterable[Any] | st.SearchStrategy[Any],
    *,
    malformed: Sequence[Any] = (),
    settings: Settings | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check a reward source on ``observations`` (a list, or a Hypothesis strategy).

    Parameters
    ----------
    source
        The :class:`~speechbandit.RewardSource` under test.
    observations
        What it scores: ratings, transcripts, ballots...
    malformed
        Observations it must refuse with an
        :class:`~speechbandit.InvalidArgumentError` (empty: the law is skipped).

    Examples
    --------
    >>> from speechbandit.rewards import UserRating
    >>> from speechbandit.testing import check_reward_source
    >>> check_reward_source(UserRating(), range(1, 8), malformed=[0, 8, "6"]).ok
    True
    """
    strategy = _observations(observations)
    config = settings or Settings(
        max_examples=50,
        deadline=None,
        database=None,
        derandomize=True,
        phases=[Phase.explicit, Phase.generate, Phase.shrink],
    )

    def kind() -> None:
        assert isinstance(source, RewardSource), "no signal property or reward method"
        assert isinstance(source.signal, str) and source.signal, (
            f"signal must be a non-empty str, got {source.signal!r}"
        )

    def values() -> None:
        @config
        @given(observation=strategy)
        def law(observation: Any) -> None:
            value = source.reward(observation)
            if value is NO_REWARD:
                return
            assert isinstance(value, numbers.Real) and not isinstance(value, bool), (
                f"reward({observation!r}) returned {value!r}, not a number or NO_REWARD"
            )
            number = float(value)
            assert math.isfinite(number) and 0.0 <= number <= 1.0, (
                f"reward({observation!r}) = {value!r} is outside [0, 1]"
            )

        law()

    def deterministic() -> None:
        @config
        @given(observation=strategy)
        def law(observation: Any) -> None:
            twin = copy.deepcopy(source)
            first = source.reward(observation)
            assert source.reward(observation) == first, f"reward({observation!r}) changed"
            assert twin.reward(observation) == first, "a copy of the source scored otherwise"

        law()

    def refuses() -> None:
        if not malformed:
            raise Skip("no malformed observations given")

        @config
        @given(observation=strategy, bad=st.sampled_from(list(malformed)))
        def law(observation: Any, bad: Any) -> None:
            expected = copy.deepcopy(source).reward(observation)
            _refuses(lambda: source.reward(bad), InvalidArgumentError, f"reward({bad!r})")
            assert source.reward(observation) == expected, "a refused observation changed it"

        law()

    laws = [kind, values, deterministic, refuses]
    results = [run_law(n, law) for n, law in zip(REWARD_SOURCE_LAWS, laws, strict=True)]
    return _finish(type(source).__name__, results, raise_on_failure)


# -- synthesizers --------------------------------------------------------------

SYNTHESIZER_LAWS: tuple[str, ...] = (
    "is a synthesizer",
    "speaks a text as audio",
    "faster speaking rates give shorter speech",
    "bad text and rates are refused",
    "backend failures are AdapterErrors",
    "close is idempotent and final",
)


def check_synthesizer(
    make: Callable[[], Any],
    *,
    text: str = "The bookshop is on the second floor, next to the escalator.",
    rates: Sequence[float] = (0.8, 1.2, 1.6),
    failing: Callable[[], Any] | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the synthesizers ``make()`` builds (each law builds and closes its own).

    Parameters
    ----------
    make
        Builds a :class:`~speechbandit.adapters.speech.Synthesizer` on the real backend.
    text, rates
        What to say, and the speaking rates (the study's 0.80, 1.20, 1.60)
        whose speech must get strictly shorter in that order.
    failing
        Builds one whose backend fails (a voice that does not exist, a
        server answering 503); its failures must be
        :class:`~speechbandit.AdapterError`. None skips that law.
    """
    from ..adapters.speech import Audio, Synthesizer

    def kind() -> None:
        with make() as synth:
            assert isinstance(synth, Synthesizer), "no synthesize or close method"

    def speaks() -> None:
        with make() as synth:
            audio = synth.synthesize(text, speaking_rate=1.0)
            assert isinstance(audio, Audio), f"synthesize returned {type(audio).__name__}"
            assert audio.duration > 0 and audio.sample_rate > 0, f"empty speech {audio!r}"

    def honours_rates() -> None:
        with make() as synth:
            durations = [synth.synthesize(text, speaking_rate=r).duration for r in sorted(rates)]
        assert all(a > b for a, b in zip(durations, durations[1:], strict=False)), (
            f"rates {sorted(rates)} gave durations {durations}: not strictly shorter"
        )

    def refuses() -> None:
        with make() as synth:
            rates: list[object] = [0.1, 2.5, float("nan"), float("inf"), "fast", True, None]
            for rate in rates:
                _refuses(
                    partial(synth.synthesize, text, speaking_rate=rate),
                    InvalidArgumentError,
                    f"speaking_rate={rate!r}",
                )
            for bad in ("", "   ", None, 3):
                _refuses(partial(synth.synthesize, bad), InvalidArgumentError, f"text={bad!r}")

    def failures() -> None:
        if failing is None:
            raise Skip("no failing backend given")
        synth = failing()
        try:
            _refuses(lambda: synth.synthesize(text), AdapterError, "a failing backend")
        finally:
            synth.close()

    def closes() -> None:
        _close_law(make, lambda synth: synth.synthesize(text))

    laws = [kind, speaks, honours_rates, refuses, failures, closes]
    results = [run_law(n, law) for n, law in zip(SYNTHESIZER_LAWS, laws, strict=True)]
    with make() as sample:
        subject = type(sample).__name__
    return _finish(subject, results, raise_on_failure)


# -- responders ----------------------------------------------------------------

RESPONDER_LAWS: tuple[str, ...] = (
    "is a responder",
    "answers at every verbosity",
    "bad history, text and verbosity are refused",
    "backend failures are AdapterErrors",
    "close is idempotent and final",
)


def check_responder(
    make: Callable[[], Any],
    *,
    verbosities: Sequence[str] = ("concise", "detailed"),
    failing: Callable[[], Any] | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the responders ``make()`` builds (each law builds and closes its own).

    ``failing`` builds one whose backend fails (a server answering 500, a
    refused connection); its failures must be :class:`~speechbandit.AdapterError`.
    """
    from ..adapters.gpt import Responder

    history = [("user", "Hello!"), ("assistant", "Hello! How can I help?")]

    def kind() -> None:
        with make() as responder:
            assert isinstance(responder, Responder), "no respond or close method"

    def answers() -> None:
        with make() as responder:
            for verbosity in verbosities:
                for past in ([], history):
                    reply = responder.respond(past, "Where is the bookshop?", verbosity=verbosity)
                    assert isinstance(reply, str) and reply.strip(), (
                        f"verbosity={verbosity!r}: reply {reply!r} is not a non-empty str"
                    )

    def refuses() -> None:
        with make() as responder:
            level = verbosities[0]
            cases: list[tuple[Callable[[], object], str]] = [
                (lambda: responder.respond([], "Hi", verbosity="loud"), "verbosity='loud'"),
                (lambda: responder.respond("nope", "Hi", verbosity=level), "history='nope'"),
                (
                    lambda: responder.respond([("robot", "x")], "Hi", verbosity=level),
                    "a history role 'robot'",
                ),
                (lambda: responder.respond([], 3, verbosity=level), "user_text=3"),
            ]
            for call, what in cases:
                _refuses(call, InvalidArgumentError, what)

    def failures() -> None:
        if failing is None:
            raise Skip("no failing backend given")
        responder = failing()
        try:
            _refuses(
                lambda: responder.respond([], "Hi", verbosity=verbosities[0]),
                AdapterError,
                "a failing backend",
            )
        finally:
            responder.close()

    def closes() -> None:
        _close_law(make, lambda r: r.respond([], "Hi", verbosity=verbosities[0]))

    laws = [kind, answers, refuses, failures, closes]
    results = [run_law(n, law) for n, law in zip(RESPONDER_LAWS, laws, strict=True)]
    with make() as sample:
        subject = type(sample).__name__
    return _finish(subject, results, raise_on_failure)


# -- robot drivers -------------------------------------------------------------

DRIVER_LAWS: tuple[str, ...] = (
    "is a driver",
    "answers the loop's commands",
    "bad commands are refused before anything is sent",
    "a lost robot is an AdapterError or a dropped command",
    "close is idempotent and final",
)


def _declared_axes(driver: Any) -> dict[str, tuple[float, float]]:
    """The driver's axes and ranges, checked: a non-empty mapping of name to (low, high)."""
    axes = driver.axes
    assert isinstance(axes, Mapping) and axes, f"axes must be a non-empty mapping, got {axes!r}"
    checked = {}
    for name, bounds in axes.items():
        assert isinstance(name, str) and name, f"an axis name must be a str, got {name!r}"
        assert (
            isinstance(bounds, tuple)
            and len(bounds) == 2
            and all(isinstance(b, numbers.Real) and not isinstance(b, bool) for b in bounds)
            and bounds[0] < bounds[1]
        ), f"axis {name!r}: the range must be (low, high) with low < high, got {bounds!r}"
        checked[name] = (float(bounds[0]), float(bounds[1]))
    return checked


def _middle(bounds: tuple[float, float]) -> int:
    return round((bounds[0] + bounds[1]) / 2)


def check_driver(
    make: Callable[[], Any],
    *,
    disconnect: Callable[[Any], None] | None = None,
    raise_on_failure: bool = True,
) -> ConformanceReport:
    """Check the robot drivers ``make()`` builds, as the loop uses them.

    Any :class:`~speechbandit.protocols.Driver`: the loop calls
    ``pose(duration_ms=, **angles)`` on the axes the driver declares in
    ``axes`` (with their ranges), ``leds((r, g, b))`` and
    ``say_gestures(text, limit=)``, and treats any exception as a robot to go
    on without. The laws take the axes and ranges the driver declares: a pose
    inside them works, an angle outside them or an axis it does not have is
    refused.

    Parameters
    ----------
    make
        Opens a driver on a real robot or an emulator (the Sota's on a pty).
    disconnect
        ``disconnect(driver)`` takes the robot away (the emulator's
        ``hangup``); afterwards commands must raise an
        :class:`~speechbandit.AdapterError`, or return False with a warning in
        a dropping mode. None skips that law.
    """
    from ..protocols import Driver

    def kind() -> None:
        with make() as driver:
            assert isinstance(driver, Driver), (
                f"{type(driver).__name__} lacks a member of the Driver protocol "
                "(axes, pose, leds, say_gestures, close)"
            )
            _declared_axes(driver)

    def some_pose(driver: Any) -> dict[str, int]:
        axes = _declared_axes(driver)
        return {name: _middle(bounds) for name, bounds in list(axes.items())[:2]}

    def commands() -> None:
        with make() as driver:
            assert driver.pose(duration_ms=300, **some_pose(driver)) is True, "pose failed"
            assert driver.leds((0, 160, 255)) is True, "leds failed"
            played = driver.say_gestures("The toilets are on your left, thank you.", limit=2)
            assert isinstance(played, list) and len(played) <= 2, f"say_gestures: {played!r}"
            assert all(isinstance(g, str) for g in played), f"gesture names: {played!r}"

    def refuses() -> None:
        with make() as driver:
            axes = _declared_axes(driver)
            axis, (low, high) = next(iter(axes.items()))
            beyond = round(high + max(1.0, high - low))
            stranger = "NOT_AN_AXIS"
            while stranger in axes:
                stranger += "_"
            cases: list[tuple[Callable[[], object], str]] = [
                (lambda: driver.pose(duration_ms=300, **{axis: beyond}), f"{axis}={beyond}"),
                (lambda: driver.pose(duration_ms=-1, **{axis: _middle((low, high))}), "-1 ms"),
                (lambda: driver.pose(duration_ms=300, **{stranger: 0}), "an unknown axis"),
                (lambda: driver.leds((300, 0, 0)), "an LED colour of 300"),
                (lambda: driver.say_gestures(3), "say_gestures(3)"),
            ]
            for call, what in cases:
                _refuses(call, InvalidArgumentError, what)
            assert driver.pose(duration_ms=300, **some_pose(driver)) is True, (
                "refusals broke the driver"
            )

    def lost() -> None:
        if disconnect is None:
            raise Skip("no way to disconnect the robot given")
        with make() as driver:
            pose = some_pose(driver)
            disconnect(driver)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    result = driver.pose(duration_ms=300, **pose)
                except AdapterError:
                    return
                except SpeechBanditError as exc:
                    raise AssertionError(
                        f"a lost robot raised {type(exc).__name__}, not an AdapterError"
                    ) from exc
            assert result is False and caught, (
                f"a lost robot's pose returned {result!r} with {len(caught)} warnings, "
                "not an AdapterError or False with a warning"
            )

    def closes() -> None:
        _close_law(make, lambda d: d.pose(duration_ms=300, **some_pose(d)))

    laws = [kind, commands, refuses, lost, closes]
    results = [run_law(n, law) for n, law in zip(DRIVER_LAWS, laws, strict=True)]
    with make() as sample:
        subject = type(sample).__name__
    return _finish(subject, results, raise_on_failure)
