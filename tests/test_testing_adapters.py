"""Every shipped reward source and adapter passes the kit's checks, on real backends;
sources and adapters broken on purpose fail them; the kit's fixtures and strategies work."""

from __future__ import annotations

import base64
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from speechbandit import NO_REWARD, SPEECH_ARMS, ThompsonSampling
from speechbandit.adapters.gpt import TemplateResponder
from speechbandit.errors import ClosedError
from speechbandit.rewards import ConversationClosure, MajorityVote, MinTurns, UserRating
from speechbandit.testing import (
    ConformanceError,
    check_driver,
    check_responder,
    check_reward_source,
    check_synthesizer,
)
from speechbandit.testing import strategies as sbst
from speechbandit.testing.http import StubReply, StubRequest

MALFORMED_TRANSCRIPTS = ["hello", 3, [("alien", "x")], [("user", 3)], [object()]]


# -- reward sources -----------------------------------------------------------


def test_user_rating_passes() -> None:
    report = check_reward_source(UserRating(), range(1, 8), malformed=[0, 8, "6", 6.5, True])
    assert report.ok and not any(r.outcome == "skipped" for r in report.results)


@pytest.mark.parametrize("source", [ConversationClosure(), MinTurns(2)], ids=["R_c", "R_t"])
def test_transcript_rewards_pass(source: Any) -> None:
    check_reward_source(source, sbst.transcripts(), malformed=MALFORMED_TRANSCRIPTS)


def test_majority_vote_passes() -> None:
    votes = st.dictionaries(st.sampled_from("ABC"), st.booleans(), max_size=3)
    check_reward_source(MajorityVote(3), votes, malformed=[[("A", "yes")], {"A": 1}])


class Generous:
    signal = "R_x"

    def reward(self, rating: int) -> float:
        return rating / 6  # 7 of 7 is more than 1


class Moody:
    signal = "R_x"

    def __init__(self) -> None:
        self.calls = 0

    def reward(self, rating: int) -> float:
        self.calls += 1
        return float(self.calls % 2)


class Lenient(UserRating):
    def reward(self, rating: object) -> Any:
        return NO_REWARD if not isinstance(rating, int) else super().reward(rating)


@pytest.mark.parametrize(
    ("source", "law"),
    [
        (Generous(), "rewards are in [0, 1] or NO_REWARD"),
        (Moody(), "rewards are deterministic"),
        (Lenient(), "malformed observations are refused and change nothing"),
        (object(), "is a reward source"),
    ],
    ids=["out-of-range", "non-deterministic", "accepts-garbage", "not-a-source"],
)
def test_broken_reward_sources_fail(source: Any, law: str) -> None:
    report = check_reward_source(source, [1, 6, 7], malformed=["6"], raise_on_failure=False)
    assert report[law].outcome == "failed", report
    with pytest.raises(ConformanceError):
        check_reward_source(source, [1, 6, 7], malformed=["6"])


# -- synthesizers -------------------------------------------------------------

needs_espeak = pytest.mark.skipif(
    shutil.which("espeak-ng") is None, reason="espeak-ng is not installed"
)


@needs_espeak
def test_espeak_passes() -> None:
    from speechbandit.adapters.espeak import EspeakTTS

    report = check_synthesizer(EspeakTTS, failing=lambda: EspeakTTS("xx-nonexistent"))
    assert report.ok and not any(r.outcome == "skipped" for r in report.results), report


@needs_espeak
def test_a_synthesizer_ignoring_the_rate_fails() -> None:
    from speechbandit.adapters.espeak import EspeakTTS

    class Monotone(EspeakTTS):
        def synthesize(self, text: str, *, speaking_rate: float = 1.0) -> Any:
            super().synthesize(text, speaking_rate=speaking_rate)  # checks the rate ...
            return super().synthesize(text)  # ... and speaks at the normal one

    report = check_synthesizer(Monotone, raise_on_failure=False)
    assert report["faster speaking rates give shorter speech"].outcome == "failed"


def test_google_tts_passes_against_a_loopback_server(stub_server: Any) -> None:
    pytest.importorskip("google.cloud.texttospeech")
    from google.auth.credentials import AnonymousCredentials
    from google.cloud import texttospeech as tts
    from google.cloud.texttospeech_v1.services.text_to_speech.transports.rest import (
        TextToSpeechRestTransport,
    )

    from speechbandit.adapters.google_tts import GoogleTTS
    from speechbandit.adapters.speech import Audio

    def speech(request: StubRequest) -> StubReply:
        # One second of audio at rate 1.0, shorter as the requested rate rises.
        rate = request.body["audioConfig"].get("speakingRate") or 1.0
        frames = int(24000 / rate)
        audio = Audio.from_pcm(b"\x00\x01" * frames, sample_rate=24000)
        return StubReply(200, {"audioContent": base64.b64encode(audio.wav).decode()})

    def synthesizer(server: Any) -> GoogleTTS:
        transport = TextToSpeechRestTransport(
            host=server.host, url_scheme="http", credentials=AnonymousCredentials()
        )
        return GoogleTTS(client=tts.TextToSpeechClient(transport=transport))

    good = stub_server(speech)
    down = stub_server(lambda request: StubReply(403, {"error": {"code": 403, "message": "no"}}))
    report = check_synthesizer(lambda: synthesizer(good), failing=lambda: synthesizer(down))
    assert report.ok and not any(r.outcome == "skipped" for r in report.results), report


# -- responders ---------------------------------------------------------------


def test_template_responder_passes() -> None:
    report = check_responder(TemplateResponder)
    assert report.ok
    assert report["backend failures are AdapterErrors"].outcome == "skipped"  # it has none


def test_openai_responder_passes_against_a_loopback_server(
    stub_server: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("openai")
    from speechbandit.adapters.gpt import OpenAIResponder

    for name in ("OPENAI_API_KEY", "OPENAI_BASE_URL"):
        monkeypatch.delenv(name, raising=False)

    def chat(request: StubRequest) -> StubReply:
        message = {"role": "assistant", "content": "On the second floor."}
        return StubReply(
            200,
            {
                "id": "chatcmpl-1",
                "object": "chat.completion",
                "created": 0,
                "model": request.body["model"],
                "choices": [{"index": 0, "message": message, "finish_reason": "stop"}],
            },
        )

    good = stub_server(chat)
    down = stub_server(lambda request: StubReply(401, {"error": {"message": "bad key"}}))
    report = check_responder(
        lambda: OpenAIResponder("m", base_url=good.url("/v1"), max_retries=0),
        failing=lambda: OpenAIResponder("m", base_url=down.url("/v1"), max_retries=0),
    )
    assert report.ok and not any(r.outcome == "skipped" for r in report.results), report


def test_a_responder_still_answering_after_close_fails() -> None:
    class Undying(TemplateResponder):
        def close(self) -> None:
            pass

    report = check_responder(Undying, raise_on_failure=False)
    assert report["close is idempotent and final"].outcome == "failed"


# -- the Sota driver, on the emulator's pty -----------------------------------


def test_sota_driver_passes(sota_emulator: Any) -> None:
    pytest.importorskip("serial")
    from speechbandit.adapters.sota import SotaDriver

    def disconnect(driver: Any) -> None:
        sota_emulator.hangup()

    def make() -> Any:
        sota_emulator.reopen()
        return SotaDriver.open(sota_emulator.port, timeout=0.05, retries=1)

    report = check_driver(make, disconnect=disconnect)
    assert report.ok and not any(r.outcome == "skipped" for r in report.results), report


def test_a_driver_that_sends_bad_poses_fails(sota_emulator: Any) -> None:
    pytest.importorskip("serial")
    from speechbandit.adapters.sota import SotaDriver

    class Trusting(SotaDriver):
        def pose(self, *, duration_ms: int, **angles: float) -> bool:
            return True  # checks nothing, sends nothing

    report = check_driver(
        lambda: Trusting.open(sota_emulator.port, timeout=0.05), raise_on_failure=False
    )
    assert report["bad commands are refused before anything is sent"].outcome == "failed"


# -- the fixtures -------------------------------------------------------------


def test_learner_factory_opens_resumes_and_closes(learner_factory: Any, ledger_path: Path) -> None:
    learner = learner_factory()
    decision = learner.decide()
    learner.reward(decision.id, 1.0)
    learner.close()
    resumed = learner_factory()
    assert resumed.path == ledger_path
    assert resumed.posterior(decision.arm).alpha == 2.0
    other = learner_factory(
        ThompsonSampling(SPEECH_ARMS, seed=1), path=ledger_path.with_name("b.db")
    )
    assert other.decision_ids() == []


@pytest.fixture
def leaked(learner_factory: Any) -> Iterator[Any]:
    learner = learner_factory()
    yield learner
    assert learner.closed is False  # still open while the test's fixtures are torn down


def test_learner_factory_closes_what_it_opened(leaked: Any) -> None:
    assert not leaked.closed


def test_sota_emulator_fixture_serves_a_pty(sota_emulator: Any) -> None:
    assert sota_emulator.port.startswith("/dev/")


def test_closed_errors_are_closed_errors() -> None:
    responder = TemplateResponder()
    responder.close()
    with pytest.raises(ClosedError):
        responder.respond([], "Hi", verbosity="concise")


# -- the strategies -----------------------------------------------------------


class Spec:
    """A stand-in for speechbandit.context.ContextSpec: variables and their levels."""

    variables = {"crowd": ("no", "yes"), "hour": ("morning", "afternoon", "evening")}


@given(context=sbst.contexts(Spec()))
def test_contexts_use_the_spec_levels(context: dict[str, object]) -> None:
    assert set(context) <= set(Spec.variables)
    assert all(context[name] in Spec.variables[name] for name in context)


@given(context=sbst.contexts(Spec(), partial=False))
def test_full_contexts_name_every_variable(context: dict[str, object]) -> None:
    assert set(context) == set(Spec.variables)


@given(states=sbst.beta_states(SPEECH_ARMS))
def test_beta_states_cover_every_arm(states: dict[str, Any]) -> None:
    assert list(states) == [a.name for a in SPEECH_ARMS]
    policy = ThompsonSampling(SPEECH_ARMS, prior={n: (b.alpha, b.beta) for n, b in states.items()})
    assert abs(sum(policy.propensities().values()) - 1.0) < 1e-9


@given(stream=sbst.reward_streams(kind="fractional"))
def test_fractional_streams_are_observer_shares(stream: list[Any]) -> None:
    assert all(r is NO_REWARD or r in (0.0, 1 / 3, 2 / 3, 1.0) for r in stream)


@given(grid=sbst.arm_grids())
def test_arm_grids_are_policies_arms(grid: Any) -> None:
    assert ThompsonSampling(grid).arms == grid


@given(talk=sbst.transcripts(closing=True))
def test_closing_transcripts_close(talk: Any) -> None:
    assert ConversationClosure().reward(talk) == 1.0


@given(talk=sbst.transcripts(closing=False))
def test_open_transcripts_do_not_close(talk: Any) -> None:
    assert ConversationClosure().reward(talk) in (0.0, NO_REWARD)


class Categorical:
    def __init__(self, name: str, levels: tuple[str, ...]) -> None:
        self.name, self.levels = name, levels


class Continuous:
    def __init__(self, name: str, center: float, scale: float) -> None:
        self.name, self.center, self.scale = name, center, scale


class VariableSpec:
    """Like ContextSpec: ``variables`` is a tuple of categorical and continuous variables."""

    variables = (Categorical("crowd", ("no", "yes")), Continuous("people", 2.0, 1.0))


@given(context=sbst.contexts(VariableSpec(), partial=False))
def test_contexts_from_variable_objects(context: dict[str, Any]) -> None:
    assert context["crowd"] in ("no", "yes")
    assert isinstance(context["people"], float) and -1.0 <= context["people"] <= 5.0
