"""Random damage to a store: it opens with the rewards it acknowledged, or says it is corrupt.

Hypothesis flips bytes in, and cuts the end off, a small store of each
backend. Opening it (read-only, and for a writer) must give exactly the
acknowledged rewards or raise CorruptStoreError (for a cut-off store: the
rewards of what is left, none changed); never another exception, and never a
changed file.
"""

from __future__ import annotations

import functools
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from speechbandit import SPEECH_ARMS, InvalidArgumentError, Learner, ThompsonSampling
from speechbandit.ledger import CorruptStoreError, TornRecordWarning

Rewards = dict[tuple[str, str], float]


@functools.cache
def _pristine(
    suffix: str,
) -> tuple[bytes, tuple[str, ...], tuple[tuple[tuple[str, str], float], ...]]:
    """A small store's bytes, its decision ids and its acknowledged rewards."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"store{suffix}"
        now = [1_700_000_000.0]
        rewards: Rewards = {}
        ids = []
        with Learner.open(
            path, ThompsonSampling(SPEECH_ARMS, seed=2), clock=lambda: now[0]
        ) as live:
            for number in range(8):
                now[0] += 30.0
                decision = live.decide({"visitor": number})
                ids.append(decision.id)
                live.reward(decision.id, float(number % 2))
                rewards[(decision.id, "R_u")] = float(number % 2)
                if number % 3 == 0:
                    live.reward(decision.id, number % 7 + 1, signal="rating")
                    rewards[(decision.id, "rating")] = float(number % 7 + 1)
        return path.read_bytes(), tuple(ids), tuple(rewards.items())


def _stored(learner: Learner) -> Rewards:
    return {
        (did, signal): reward.value
        for did in learner.decision_ids()
        for signal, reward in learner.decision(did).rewards.items()
    }


def _open_and_compare(path: Path, ids: tuple[str, ...], expected: Rewards, cut: bool) -> None:
    """Open read-only and for writing; compare what is stored with what was acknowledged."""
    # The first record: a JSON line, or SQLite's first page plus the schema's pages.
    first = _pristine(path.suffix)[0].find(b"\n") + 1 if path.suffix == ".jsonl" else 4 * 4096
    before = {p.name: p.read_bytes() for p in path.parent.iterdir()}
    for readonly in (True, False):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TornRecordWarning)
            try:
                with Learner.open(path, readonly=readonly) as learner:
                    stored = _stored(learner)
                    decided = learner.decision_ids()
            except CorruptStoreError:
                pass
            except InvalidArgumentError as exc:  # cut before its first record: no ledger left
                assert cut and "holds no ledger yet" in str(exc)
                assert len(path.read_bytes()) < first
            else:
                if cut:  # what is left is a prefix of what was acknowledged, unchanged
                    assert tuple(decided) == ids[: len(decided)]
                    assert stored == {k: v for k, v in expected.items() if k in stored}
                else:
                    assert tuple(decided) == ids and stored == expected
        after = {p.name: p.read_bytes() for p in path.parent.iterdir()}
        assert after == before


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_flipped_bytes_open_the_same_or_are_corrupt(suffix: str, data: st.DataObject) -> None:
    """One to three flipped bytes anywhere: the same rewards, or CorruptStoreError."""
    pristine, ids, rewards = _pristine(suffix)
    damaged = bytearray(pristine)
    for _ in range(data.draw(st.integers(1, 3), label="flips")):
        position = data.draw(st.integers(0, len(damaged) - 1), label="position")
        damaged[position] ^= data.draw(st.integers(1, 255), label="mask")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"store{suffix}"
        path.write_bytes(bytes(damaged))
        _open_and_compare(path, ids, dict(rewards), cut=False)


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fraction=st.floats(0.0, 1.0, exclude_max=True))
@example(fraction=0.9712974954550305)  # .db: a body's crc cell reads NULL (was a TypeError)
def test_a_cut_off_store_opens_a_prefix_or_is_corrupt(suffix: str, fraction: float) -> None:
    """The end cut off anywhere: what is left, unchanged, or CorruptStoreError."""
    pristine, ids, rewards = _pristine(suffix)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / f"store{suffix}"
        path.write_bytes(pristine[: int(len(pristine) * fraction)])
        _open_and_compare(path, ids, dict(rewards), cut=True)
