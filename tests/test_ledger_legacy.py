"""First-release (speechbandit 0.1) stores: refused with the upgrade command, and upgraded exactly.

The fixtures in tests/data/ledger_v1/ were written by speechbandit 0.1, and
continuation.json holds what 0.1 itself did when it continued each of them
(both made by tests/data/ledger_v1/make_fixtures.py with 0.1 on the path).

What resumes exactly: the policy's whole stored state when the learner opens
(posteriors, cold-start counts, every random generator's state and the
pre-drawn samples), the pending decisions, and the decisions after it for as
long as today's Thompson sampler consumes its generator as 0.1's did. The
second wave changed how large a block of samples ThompsonSampling draws after
an update (0.1 went back to one draw; today's sizes the block by the draws the
arm used, commit 3767b1f), so from the first refill of a block the same
generator state gives other draws: for these fixtures, from the sixth (Thompson)
and seventh (cold start) next decision. That is the sampler, not the store.
"""

from __future__ import annotations

import fcntl
import json
import os
import shlex
import shutil
import sqlite3
import warnings
from pathlib import Path

import pytest

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling
from speechbandit.cli import main
from speechbandit.errors import InvalidArgumentError
from speechbandit.ledger import (
    CorruptStoreError,
    LegacyStoreError,
    TornRecordWarning,
    interactions,
    open_store,
    replay,
    upgrade_store,
)
from speechbandit.policies import LEGACY_KINDS

DATA = Path(__file__).parent / "data" / "ledger_v1"
STORES = ("thompson.db", "thompson.jsonl", "coldstart.db", "coldstart.jsonl")
EXPECTED = json.loads((DATA / "continuation.json").read_text())
#: How many next decisions of each fixture today's sampler makes as 0.1 did (see above).
SAME_DRAWS = {"thompson.db": 5, "thompson.jsonl": 5, "coldstart.db": 6, "coldstart.jsonl": 6}


class Clock:
    """The clock make_fixtures.py continued the stores with."""

    def __init__(self, start: float) -> None:
        self.now = start

    def __call__(self) -> float:
        self.now += 7.0
        return self.now


def _copy(name: str, folder: Path) -> Path:
    path = folder / name
    shutil.copy(DATA / name, path)
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _continue(path: Path) -> dict[str, object]:
    """What make_fixtures.py's ``continuation`` records, with today's code."""
    seen: dict[str, object] = {}
    with Learner.open(path, clock=Clock(1_700_000_000.0 + 10_000.0)) as learner:
        seen["pending"] = learner.pending_ids()
        seen["state_at_open"] = learner.policy.to_dict()["state"]
        seen["posteriors_before"] = {k: [b.alpha, b.beta] for k, b in learner.posteriors().items()}
        steps = []
        for step in range(12):
            decision = learner.decide({"visitors": step % 3})
            if step % 2 == 0:
                learner.reward(decision.id, float(step % 4 == 0))
            steps.append(
                {
                    "arm": decision.arm.name,
                    "propensities": decision.propensities,
                    "posteriors": {k: [b.alpha, b.beta] for k, b in learner.posteriors().items()},
                }
            )
        seen["steps"] = steps
        seen["pending_after"] = len(learner.pending_ids())
    return seen


@pytest.mark.parametrize("name", STORES)
def test_a_first_release_store_is_refused_naming_the_upgrade(tmp_path: Path, name: str) -> None:
    path = _copy(name, tmp_path)
    before = _files(tmp_path)
    for attempt in (
        lambda: Learner.open(path),
        lambda: Learner.open(path, readonly=True),
        lambda: Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)),
        lambda: open_store(path),
        lambda: interactions(path),
    ):
        with pytest.raises(LegacyStoreError, match="written by speechbandit 0.1") as caught:
            attempt()
        assert isinstance(caught.value, CorruptStoreError)
        assert f"speechbandit ledger upgrade {path} " in str(caught.value)
        assert _files(tmp_path) == before  # not a byte written, no file added
    # The command in the message works as given.
    command = str(caught.value).split("upgrade it with: ")[1].split(" (")[0]
    argv = shlex.split(command)
    assert argv[:3] == ["speechbandit", "ledger", "upgrade"]
    assert main(argv[1:]) == 0
    assert _files(tmp_path)[name] == before[name]
    with Learner.open(argv[4], readonly=True) as learner:
        assert len(learner) > 0


def test_other_files_are_still_plain_corrupt_stores(tmp_path: Path) -> None:
    other = tmp_path / "notes.db"
    with sqlite3.connect(other) as db:
        db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        db.execute("INSERT INTO meta VALUES ('format', 'something else'), ('version', '1')")
    db.close()
    with pytest.raises(CorruptStoreError) as caught:
        Learner.open(other)
    assert not isinstance(caught.value, LegacyStoreError)
    lines = tmp_path / "notes.jsonl"
    lines.write_bytes(b'{"v":1,"type":"config","format":"other"}\n')
    with pytest.raises(CorruptStoreError) as caught:
        Learner.open(lines)
    assert not isinstance(caught.value, LegacyStoreError)
    with pytest.raises(CorruptStoreError, match="not a first-release"):
        upgrade_store(lines, tmp_path / "new.db")
    assert not (tmp_path / "new.db").exists()


@pytest.mark.parametrize("name", STORES)
@pytest.mark.parametrize("suffix", [".db", ".jsonl", ".sqlite3"])
def test_the_upgraded_store_continues_exactly_as_0_1_would(
    tmp_path: Path, name: str, suffix: str
) -> None:
    old = _copy(name, tmp_path)
    before = old.read_bytes()
    new = tmp_path / f"upgraded{suffix}"
    events = upgrade_store(old, new)
    assert events == len((DATA / name.replace(".db", ".jsonl")).read_bytes().splitlines())
    assert old.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([name, new.name])
    # Replaying the whole log from its first event agrees with the checkpoints.
    with Learner.open(new, readonly=True) as learner:
        assert replay(new).posteriors() == learner.posteriors()
    _assert_continues_as_0_1(_continue(new), name)


def _as_stored_by_0_1(new: object, old: object) -> object:
    """``new`` (a state stored today) cut to the fields 0.1 stored, kinds named as 0.1 did."""
    if isinstance(old, dict) and isinstance(new, dict):
        return {
            key: (
                {v: k for k, v in LEGACY_KINDS.items()}.get(new[key], new[key])
                if key == "policy" and isinstance(new.get(key), str)
                else _as_stored_by_0_1(new.get(key), value)
            )
            for key, value in old.items()
        }
    if isinstance(old, list) and isinstance(new, list):
        return [_as_stored_by_0_1(n, o) for n, o in zip(new, old, strict=False)] + new[len(old) :]
    return new


def _assert_continues_as_0_1(seen: dict[str, object], name: str) -> None:
    expected = EXPECTED[name]
    state = seen["state_at_open"]
    assert _as_stored_by_0_1(state, expected["state_at_open"]) == expected["state_at_open"]
    assert seen["pending"] == expected["pending"]
    assert seen["posteriors_before"] == expected["posteriors_before"]
    steps, old_steps = seen["steps"], expected["steps"]
    assert isinstance(steps, list)
    same = SAME_DRAWS[name]
    # Arms and posteriors exactly; propensities to 1e-12, since the quadrature's
    # last bit follows the numpy and scipy releases the environment has (a newer
    # scipy moved one value by an ulp), not the store.
    assert [_without_propensities(s) for s in steps[:same]] == [
        _without_propensities(s) for s in old_steps[:same]
    ]
    for new_step, old_step in zip(steps[: same + 1], old_steps[: same + 1], strict=True):
        assert new_step["propensities"] == pytest.approx(old_step["propensities"], rel=1e-12)
    # The step after differs only because the sampler draws other samples
    # (see the module docstring): its propensities, a function of the
    # posteriors alone, still agree.
    assert steps[same]["arm"] != old_steps[same]["arm"]


def _without_propensities(step: object) -> object:
    assert isinstance(step, dict)
    return {key: value for key, value in step.items() if key != "propensities"}


@pytest.mark.parametrize("name", ["thompson.jsonl", "coldstart.db"])
def test_the_upgraded_store_takes_the_same_policy_without_a_mismatch(
    tmp_path: Path, name: str
) -> None:
    new = tmp_path / "new.db"
    upgrade_store(_copy(name, tmp_path), new)
    if name.startswith("thompson"):
        policy = ThompsonSampling(SPEECH_ARMS, seed=1)
    else:
        policy = ColdStart(ThompsonSampling(SPEECH_ARMS, seed=2), pulls_per_arm=2, seed=3)
    with Learner.open(new, policy) as learner:
        assert learner.policy.name == policy.name
        decision = learner.decide()
        assert decision.policy == policy.kind
    rows = interactions(new)
    assert rows[-1]["arm"] == decision.arm.name


def test_upgrade_refuses_an_existing_new_store(tmp_path: Path) -> None:
    old = _copy("thompson.db", tmp_path)
    for existing in ("taken.db", "taken.jsonl"):
        (tmp_path / existing).write_bytes(b"mine")
    before = _files(tmp_path)
    for existing in ("taken.db", "taken.jsonl"):
        with pytest.raises(InvalidArgumentError, match="exists"):
            upgrade_store(old, tmp_path / existing)
    with pytest.raises(InvalidArgumentError, match="another file"):
        upgrade_store(old, old)
    with pytest.raises(InvalidArgumentError, match="store type"):
        upgrade_store(old, tmp_path / "new.txt")
    with pytest.raises(InvalidArgumentError, match="no store"):
        upgrade_store(tmp_path / "missing.db", tmp_path / "new.db")
    assert _files(tmp_path) == before


def _damage_jsonl(path: Path) -> None:
    lines = path.read_bytes().splitlines(keepends=True)
    for number, line in enumerate(lines):
        if b'"type":"reward"' in line and b'"learn":true' in line:
            event = json.loads(line)
            event["value"] = 6  # a raw rating the learner would refuse
            lines[number] = json.dumps(event, separators=(",", ":")).encode() + b"\n"
            break
    path.write_bytes(b"".join(lines))


def _damage_sqlite(path: Path) -> None:
    db = sqlite3.connect(path)
    with db:
        db.execute(
            "UPDATE events SET value = 0.0 WHERE seq = "
            "(SELECT min(seq) FROM events WHERE type = 'reward' AND value = 1.0 AND learn = 1)"
        )
    db.close()


@pytest.mark.parametrize("name", ["thompson.jsonl", "thompson.db"])
def test_a_failed_upgrade_leaves_no_new_store(tmp_path: Path, name: str) -> None:
    old = _copy(name, tmp_path)
    (_damage_jsonl if name.endswith(".jsonl") else _damage_sqlite)(old)
    before = _files(tmp_path)
    for suffix in (".db", ".jsonl"):
        with pytest.raises(CorruptStoreError) as caught:
            upgrade_store(old, tmp_path / f"new{suffix}")
        assert str(old) in str(caught.value)
        assert _files(tmp_path) == before  # no new store, no scratch file, old unchanged


def test_a_log_that_fails_today_s_whole_log_checks_leaves_no_new_store(tmp_path: Path) -> None:
    old = _copy("thompson.jsonl", tmp_path)
    lines = old.read_bytes().splitlines(keepends=True)
    reward = next(line for line in lines if b'"type":"reward"' in line and b'"R_u"' in line)
    event = json.loads(reward)
    event["value"] = 1.0 - event["value"]  # a second, different value for the same signal
    old.write_bytes(b"".join(lines) + json.dumps(event, separators=(",", ":")).encode() + b"\n")
    before = _files(tmp_path)
    with pytest.raises(CorruptStoreError):
        upgrade_store(old, tmp_path / "new.db")
    assert _files(tmp_path) == before


def test_a_torn_last_line_is_skipped_as_0_1_skipped_it(tmp_path: Path) -> None:
    old = _copy("thompson.jsonl", tmp_path)
    whole = old.read_bytes()
    old.write_bytes(whole + b'{"v":1,"type":"reward","time":1700')
    new = tmp_path / "new.jsonl"
    with pytest.warns(TornRecordWarning, match="never completely written"):
        upgrade_store(old, new)
    assert old.read_bytes().startswith(whole) and not old.read_bytes().endswith(b"\n")
    _assert_continues_as_0_1(_continue(new), "thompson.jsonl")


def test_a_running_first_release_writer_is_refused(tmp_path: Path) -> None:
    old = _copy("thompson.db", tmp_path)
    lock = tmp_path / "thompson.db.lock"
    lock.write_bytes(b"4242")
    fd = os.open(lock, os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # how 0.1's writer held its store
        with pytest.raises(LegacyStoreError, match="open for writing"):
            upgrade_store(old, tmp_path / "new.db")
        assert not (tmp_path / "new.db").exists()
    finally:
        os.close(fd)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        upgrade_store(old, tmp_path / "new.db")  # once it stopped


def test_the_upgrade_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    old = _copy("coldstart.jsonl", tmp_path)
    new = tmp_path / "coldstart.db"
    assert main(["ledger", "upgrade", str(old), str(new)]) == 0
    out = capsys.readouterr().out
    assert f"upgraded {old} (speechbandit 0.1) to {new}" in out
    _assert_continues_as_0_1(_continue(new), "coldstart.jsonl")
    before = _files(tmp_path)
    assert main(["ledger", "upgrade", str(old), str(new)]) == 1
    assert "exists" in capsys.readouterr().err
    assert _files(tmp_path) == before
    assert main(["ledger", "show", str(old)]) == 1
    assert "speechbandit ledger upgrade" in capsys.readouterr().err
