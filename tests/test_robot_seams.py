"""Where the robot meets the learner, the voice and the command line (issue 25's seams)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.errors import InvalidArgumentError
from speechbandit.rewards import CompositeReward, MajorityVote
from speechbandit.robot import Persona, Robot, RobotTurn


def _learner(path: Path, learn_from: str) -> Learner:
    policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=1), pulls_per_arm=1, seed=1)
    return Learner.open(path, policy, learn_from=learn_from)


def test_a_learn_from_no_source_gives_is_refused_by_name(tmp_path: Path) -> None:
    """A typo in learn_from ("Ru") is refused: the policy would never learn, silently."""
    with _learner(tmp_path / "typo.db", "Ru") as learner:
        with pytest.raises(InvalidArgumentError, match=r"'Ru'.*R_c, R_t, R_u, rating") as info:
            Robot(learner, voice=lambda turn: None)
        assert "external_signals=['Ru']" in str(info.value)
        assert len(learner) == 0  # nothing was decided or stored


def test_a_signal_from_elsewhere_is_declared(tmp_path: Path) -> None:
    """external_signals declares a signal given through robot.reward; observers and composites
    count as sources; turning the rating off makes R_u unreachable."""
    with _learner(tmp_path / "ext.db", "R_staff") as learner:
        robot = Robot(learner, voice=lambda turn: None, external_signals=["R_staff"])
        with robot.begin() as encounter:
            encounter.hear("Where are the toilets?")
        assert robot.reward(encounter.decision_id, 1.0, signal="R_staff")
        assert learner.pending_ids() == []  # learnt
        robot.close()
        with pytest.raises(InvalidArgumentError, match="external_signals"):
            Robot(learner, external_signals="R_staff")  # a string is not a list of names
    with _learner(tmp_path / "votes.db", "R_o") as learner:
        Robot(learner, observers=[MajorityVote(3, signal="R_o")]).close()
    with _learner(tmp_path / "mix.db", "mix") as learner:
        composite = CompositeReward({"R_u": 0.5, "R_t": 0.5}, signal="mix")
        Robot(learner, composites=[composite]).close()
    with _learner(tmp_path / "off.db", "R_u") as learner:
        with pytest.raises(InvalidArgumentError, match=r"'R_u'.*they give R_c, R_t"):
            Robot(learner, rating=None)


def test_every_spoken_turn_has_its_own_name_and_language(tmp_path: Path) -> None:
    """Greetings spoken before a context source's decision are not all 'turn-00'; each turn
    carries the language it is spoken in."""
    turns: list[RobotTurn] = []

    class Source:
        def context(self, utterance: str | None = None) -> dict[str, str]:
            return {"crowd": "no"}

    with _learner(tmp_path / "names.db", "R_u") as learner:
        robot = Robot(
            learner,
            voice=turns.append,
            context_source=Source(),
            persona=Persona(language="ja"),
        )
        for _ in range(2):
            with robot.begin() as encounter:
                encounter.greet()
                encounter.hear("トイレはどこですか？")
                encounter.hear("Where is the bookshop?")
        robot.close()
    names = [turn.name for turn in turns]
    assert len(names) == len(set(names)) == 6
    assert all(not name.startswith("turn") for name in names)
    assert [turn.language for turn in turns] == ["ja", "ja", "en"] * 2


@pytest.mark.slow
@pytest.mark.skipif(sys.platform != "linux", reason="the Sota emulator needs a pty")
def test_the_context_demo_keeps_one_greeting_wav_per_visitor(tmp_path: Path) -> None:
    """``speechbandit demo --context --audio N``: N greeting WAVs, and every transcript turn
    points at a file of its own that exists."""
    pytest.importorskip("speechbandit.adapters.espeak")
    import shutil

    if shutil.which("espeak-ng") is None:
        pytest.skip("espeak-ng is not installed")
    out = tmp_path / "demo"
    done = subprocess.run(
        [sys.executable, "-m", "speechbandit.cli", "demo", "--context", "--audio", "3",
         "--visitors", "3", "--no-report", "--out", str(out)],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    wavs = sorted(p.name for p in (out / "audio").glob("*.wav"))
    encounters = [json.loads(line) for line in (out / "transcripts.jsonl").read_text().splitlines()]
    pointed = [t["audio"] for e in encounters for t in e["turns"] if t["audio"] is not None]
    assert len(pointed) == len(set(pointed)) == len(wavs)
    assert all(Path(p).exists() for p in pointed)
    greetings = [e["turns"][0]["audio"] for e in encounters]
    assert len(set(greetings)) == 3 and None not in greetings


def _interrupt_mid_talk(config: Path, words: bytes, answer: str) -> str:
    """Run ``speechbandit run``, say ``words``, wait for ``answer``, SIGINT; its stdout."""
    import signal

    from .test_robot_run import read_until

    process = subprocess.Popen(
        [sys.executable, "-m", "speechbandit.cli", "run", "--config", str(config)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        assert process.stdin is not None and process.stdout is not None
        read_until(process.stdout, "= store")
        process.stdin.write(words)
        process.stdin.flush()
        seen = read_until(process.stdout, answer)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20) == 130
        return seen + process.stdout.read().decode()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        for pipe in (process.stdin, process.stdout, process.stderr):
            if pipe is not None:
                pipe.close()


@pytest.mark.slow
def test_a_visitor_interrupted_by_ctrl_c_is_rated_after_the_restart(tmp_path: Path) -> None:
    """SIGINT mid-talk stores no failure from the cut talk (no silent R_c=0, R_t=0), and the
    next run's '/rate 6' rates that visitor."""
    from speechbandit.ledger import interactions

    from .test_robot_run import run, write_config

    config = write_config(tmp_path, None)
    out = _interrupt_mid_talk(config, b"Where are the toilets?\n", "toilets are")
    assert "interrupted: none (no failure from a cut talk)" in out
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row.get("R_c") is None and row.get("R_t") is None and row["expired"] is None
    again = run(config, "/rate 6\n")
    assert again.returncode == 0, again.stderr
    assert f"= rated {row['decision_id']} (the last encounter before this run): R_u=1" in (
        again.stdout
    )
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row["R_u"] == 1.0 and row["rating"] == 6.0
    transcript = json.loads((tmp_path / "transcripts.jsonl").read_text().splitlines()[0])
    assert transcript["interrupted"] is True


@pytest.mark.slow
def test_a_transcript_signal_cut_by_ctrl_c_closes_as_missing_data(tmp_path: Path) -> None:
    """Learning from R_c, a cut talk's R_c cannot come: closed as no_reward (not R_c=0), and
    the next run's '/rate' says that visitor takes no more rewards; a goodbye already said
    is kept (R_c=1 is certain)."""
    from speechbandit.ledger import interactions

    from .test_robot_run import run, write_config

    config = write_config(tmp_path, None, **{'learn_from = "R_u"': 'learn_from = "R_c"'})
    out = _interrupt_mid_talk(config, b"Where are the toilets?\n", "toilets are")
    assert "R_c closed as missing data" in out
    (row,) = interactions(tmp_path / "sota-mall.db")
    assert row["expired"] == "no_reward" and row.get("R_c") is None
    again = run(config, "/rate 5\n")
    assert "takes no rating" in again.stdout and "no_reward" in again.stdout
    assert "no encounter to rate" not in again.stdout
    out = _interrupt_mid_talk(
        config, b"Where is the bookshop?\nThank you, bye!\n", "Have a nice day"
    )
    rows = interactions(tmp_path / "sota-mall.db")
    assert rows[-1]["R_c"] == 1.0 and rows[-1]["expired"] is None


def test_a_persona_of_another_place_never_gives_the_mall_s_directions(tmp_path: Path) -> None:
    """Place and knowledge are set independently: Persona(place=...) alone has no knowledge
    base (the template responder says so), instead of the made-up mall's directions."""
    from speechbandit.adapters.gpt import DEMO_MALL, FacilityKnowledge, Place, TemplateResponder

    library = Persona(name="Pepper", place="City Library")
    assert "City Library" in library.greeting("detailed")
    with _learner(tmp_path / "library.db", "R_u") as learner:
        with pytest.raises(InvalidArgumentError, match=r"place='City Library'.*knowledge"):
            Robot(learner, persona=library)
        own = FacilityKnowledge(
            name="City Library",
            robot_location="the entrance hall",
            robot_floor=1,
            floors={1: "lending desk, toilets"},
            places=[Place("Toilets", "toilet", 1, "past the lending desk on your left")],
        )
        robot = Robot(learner, persona=Persona(place="City Library", knowledge={"en": own}))
        reply = robot.responder.respond([], "Where is the bookshop?", verbosity="concise")
        assert "2nd floor" not in reply  # the mall's bookshop is not in the library
        robot.close()
        # A responder of its own needs no knowledge base; the mall keeps its own.
        Robot(learner, persona=library, responder=TemplateResponder(DEMO_MALL)).close()
    assert Persona().knowledge and Persona(place="Sakura Mall").knowledge


def test_rewards_print_rounded_for_people(tmp_path: Path) -> None:
    """A graded 2/3 prints as 0.667 in the loop's lines, not 0.6666666666666666."""
    from speechbandit.robot.echo import RewardEcho

    lines: list[str] = []
    with _learner(tmp_path / "round.db", "R_u") as learner:
        robot = Robot(learner, voice=lambda turn: None, external_signals=["R_staff"])
        echo = RewardEcho(robot, lines.append)
        with robot.begin() as encounter:
            encounter.hear("Hello")
        robot.reward(encounter.decision_id, 2 / 3, signal="R_staff")
        echo.close()
        robot.close()
    assert any(line.startswith("= reward R_staff=0.667 for") for line in lines), lines
