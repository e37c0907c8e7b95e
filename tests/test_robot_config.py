"""robot.toml hardening: every typo and bad value refused before anything is created.

Each case names the file, the table and the key, and leaves the folder as it
was (no store, no lock, no audio folder), byte for byte.
"""

from __future__ import annotations

import tomllib
import warnings
from pathlib import Path

import pytest

from speechbandit.ledger import STORE_SUFFIXES as SUFFIXES
from speechbandit.robot.config import STORE_SUFFIXES, ConfigError, load_config, parse_config

BASE = '[store]\npath = "robot.db"\n[speech]\nengine = "none"\n'


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def refuse(tmp_path: Path, text: str | bytes, *fragments: str) -> str:
    """Write ``text`` as robot.toml, load and open it; it must fail naming every fragment."""
    path = tmp_path / "robot.toml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, "utf-8")
    before = snapshot(tmp_path)
    with pytest.raises(ConfigError) as caught:
        load_config(path).open().close()
    message = str(caught.value)
    assert message.startswith(str(path)), message
    for fragment in fragments:
        assert fragment in message, message
    assert snapshot(tmp_path) == before  # nothing was created or changed
    assert "Traceback" not in message and "NoneType" not in message
    return message


def test_a_binary_or_non_utf8_file_is_a_config_error_naming_it(tmp_path: Path) -> None:
    """Latin-1 text, a PNG header or NUL bytes: ConfigError naming the file, no traceback."""
    refuse(tmp_path, '[store]\npath = "caf\xe9.db"\n'.encode("latin-1"), "UTF-8")
    refuse(tmp_path, b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "UTF-8")
    refuse(tmp_path, b"[store]\x00\npath = 1", "NUL")


def config_text(extra: str) -> str:
    """BASE with ``extra``; keys under a [store] or [speech] header go into BASE's table."""
    text = BASE
    rest = []
    for position, piece in enumerate(extra.split("\n[")):
        block = piece if position == 0 else "[" + piece
        header, _, keys = block.partition("\n")
        if header in ("[store]", "[speech]"):
            text = text.replace(header + "\n", header + "\n" + keys + "\n", 1)
        else:
            rest.append(block)
    return text + "\n".join(rest)


@pytest.mark.parametrize(
    ("extra", "fragments"),
    [
        ('[greetings]\nconcsie = "Hi"\n', ("[greetings] concsie: unknown key",)),
        ("[speech]\nrates = { turbo = 2.0 }", ("[speech] rates.turbo: unknown rate level",)),
        ("[speech]\nrates = { slow = 9 }", ("[speech] rates.slow: must be a number in",)),
        ('[store]\ntranscripts = "no/such/folder/t.jsonl"', ("[store] transcripts", "does not")),
        ('[store]\ntranscripts = "."', ("[store] transcripts", "is a folder")),
        ('[[rewards.observers]]\nsignal = "arm"\n', ("observers[0].signal", "column")),
        ('[[rewards.observers]]\nsignal = "R_u"\n', ("observers[0].signal", "rating")),
        ('[[rewards.observers]]\nsignal = "rating"\n', ("observers[0].signal", "rating")),
        (
            '[rewards]\nclosure = false\n[[rewards.observers]]\nsignal = "R_c"\n'
            '[[rewards.observers]]\nsignal = "R_c"\n',
            ("observers[1].signal", "twice"),
        ),
        ('[[rewards.observers]]\nsignal = "R_x"\nvoters = 2.5\n', ("observers[0].voters",)),
        ('[rewards]\nclosure = "observer"\n', ("[rewards] closure: must be one of",)),
        ('[store]\nrobot_id = ""', ("[store] robot_id: must be a non-empty string",)),
        ('[robot]\nport = "socket://"\n', ("[robot] port", "socket://HOST:PORT")),
        ("[policy]\npulls_per_arm = 2000000000000000000\n", ("[policy] pulls_per_arm",)),
        ('[policy]\nkind = "ThompsonSampling"\n', ("[policy] kind: must be one of thompson",)),
        ("[input]\nsilence_first = 0\n", ("[input] silence_first: must be a number in (0",)),
        ('[persona]\nlanguage = "fr"\n', ("[persona] language: must be one of en, ja",)),
        ('[persona]\nnmae = "Robo"\n', ("[persona] nmae: unknown key",)),
    ],
)
def test_typos_and_bad_values_are_refused_before_anything_is_created(
    tmp_path: Path, extra: str, fragments: tuple[str, ...]
) -> None:
    """Each bad value names the file, table and key; the folder is left as it was."""
    text = config_text(extra)
    tomllib.loads(text)  # the case is valid TOML: the config check refuses it
    refuse(tmp_path, text, *fragments)


def test_an_espeak_voice_that_does_not_exist_is_refused_before_starting(tmp_path: Path) -> None:
    """espeak-ng is asked about the voice first: a typo is not a silent robot."""
    refuse(
        tmp_path,
        '[store]\npath = "robot.db"\n[speech]\nengine = "espeak"\nvoice = "englsh"\n',
        "[speech] voice",
        "'englsh'",
    )
    with pytest.warns(UserWarning, match="extra 'ja'"):  # espeak-ng would read kanji
        config = parse_config({"store": {"path": "r.db"}, "speech": {"voice": "ja"}}, base=tmp_path)
    assert config.speech_options["voice"] == "ja"


def test_a_store_path_that_is_a_folder_leaves_no_lock(tmp_path: Path) -> None:
    """[store] path naming a folder is refused at parse time; no .lock file appears."""
    (tmp_path / "store.db").mkdir()
    refuse(tmp_path, '[store]\npath = "store.db"\n[speech]\nengine = "none"\n', "is a folder")


def test_every_store_suffix_the_ledger_knows_is_accepted() -> None:
    """robot.toml takes every suffix Learner.open does (one list, the ledger's)."""
    assert set(STORE_SUFFIXES) == set(SUFFIXES)
    for suffix in STORE_SUFFIXES:
        config = parse_config(
            {"store": {"path": f"r{suffix}"}, "speech": {"engine": "none"}}, base="."
        )
        assert config.store.suffix == suffix


def test_pulls_per_arm_is_the_name_and_cold_start_still_works_with_a_warning() -> None:
    """[policy] pulls_per_arm; the old cold_start warns; both at once is an error."""
    data = {"store": {"path": "r.db"}, "speech": {"engine": "none"}}
    assert parse_config({**data, "policy": {"pulls_per_arm": 3}}, base=".").pulls_per_arm == 3
    with pytest.warns(DeprecationWarning, match="pulls_per_arm"):
        assert parse_config({**data, "policy": {"cold_start": 4}}, base=".").pulls_per_arm == 4
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ConfigError, match="give one"):
            parse_config({**data, "policy": {"cold_start": 4, "pulls_per_arm": 4}}, base=".")
    for kind, name in (
        ("thompson", "ColdStart"),
        ("uniform", "Uniform"),
        ("ucb1", "UCB1"),
        ("klucb", "KLUCB"),
    ):
        config = parse_config({**data, "policy": {"kind": kind}}, base=".")
        assert type(config.policy()).__name__ == name


def test_observers_can_be_the_reward_with_the_transcript_value_beside_them(tmp_path: Path) -> None:
    """closure = "observers": the vote is R_c, the transcript's value is R_c_transcript."""
    data = {
        "store": {"path": "r.db", "learn_from": "R_c"},
        "speech": {"engine": "none"},
        "rewards": {"closure": "observers", "turns": "observers"},
    }
    config = parse_config(data, base=tmp_path)
    assert sorted(v.signal for v in config.observers) == ["R_c", "R_t"]
    assert config.closure is not None and config.closure.signal == "R_c_transcript"
    assert config.min_turns is not None and config.min_turns.signal == "R_t_transcript"
    with config.open() as deployment:
        robot = deployment.robot
        with robot.begin() as encounter:
            encounter.greet()
            encounter.hear("Thank you!")
        assert encounter.rewards == {"R_c_transcript": 1.0, "R_t_transcript": 0.0}
        for voter in ("A", "B"):
            robot.vote(encounter.decision_id, voter, False, signal="R_c")
        stored = deployment.learner.decision(encounter.decision_id).rewards
        assert stored["R_c"].value == 0.0 and stored["R_c_transcript"].value == 1.0
        assert deployment.learner.pending_ids() == []  # the vote was the learning reward


def test_the_persona_table_sets_name_place_language_and_greetings(tmp_path: Path) -> None:
    """[persona] preset/name/place/language and [greetings] make the robot's persona."""
    data = {
        "store": {"path": "r.db"},
        "speech": {"engine": "none"},
        "persona": {"preset": "sota", "language": "ja"},
        "greetings": {"concise": "いらっしゃいませ！"},
    }
    config = parse_config(data, base=tmp_path)
    assert config.persona.name == "Sota" and config.persona.language == "ja"
    assert config.persona.greeting("concise") == "いらっしゃいませ！"
    assert "Sota" in config.persona.greeting("detailed")
    neutral = parse_config({"store": {"path": "r.db"}, "speech": {"engine": "none"}}, base=".")
    assert neutral.persona.name is None and "guide robot" in neutral.persona.greeting("detailed")


def test_a_graded_rating_can_be_the_reward(tmp_path: Path) -> None:
    """[rewards] rating = "graded": the scaled 1-7 rating is R_u_graded, learnable."""
    data = {
        "store": {"path": "g.db", "learn_from": "R_u_graded"},
        "speech": {"engine": "none"},
        "rewards": {"rating": "graded"},
    }
    with parse_config(data, base=tmp_path).open() as deployment:
        robot = deployment.robot
        with robot.begin() as encounter:
            encounter.greet()
        assert robot.rate(encounter.decision_id, 4) == 0.5
        assert deployment.learner.decision(encounter.decision_id).rewards["R_u_graded"].value == 0.5
        assert deployment.learner.pending_ids() == []
    for rewards, message in (
        ({"rating": "graded", "rating_threshold": 6}, "rating_threshold: has no use"),
        ({"rating": "stars"}, 'rating: must be true, false or "graded"'),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_config({**data, "rewards": rewards}, base=tmp_path)
    with pytest.raises(ConfigError, match='set rating = "graded"'):
        parse_config({**data, "rewards": {}}, base=tmp_path)


def test_a_persona_of_another_place_is_refused_with_the_template_responder(
    tmp_path: Path,
) -> None:
    """A robot.toml persona at another place never gives the demo mall's directions."""
    data = {
        "store": {"path": "r.db"},
        "speech": {"engine": "none"},
        "persona": {"place": "City Library"},
    }
    with pytest.raises(ConfigError, match=r"\[persona\] place: 'City Library' is not the demo"):
        parse_config(data, base=tmp_path)
    assert list(tmp_path.iterdir()) == []
    # The demo mall by name, or an LLM responder told about the place, is fine.
    mall = parse_config({**data, "persona": {"place": "Sakura Mall"}}, base=tmp_path)
    assert mall.persona.knowledge
    elsewhere = parse_config(
        {**data, "responder": {"kind": "openai", "model": "local"}}, base=tmp_path
    )
    assert elsewhere.persona.place == "City Library" and not elsewhere.persona.knowledge
