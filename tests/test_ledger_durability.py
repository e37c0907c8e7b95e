"""Durability: a learner killed with SIGKILL at random moments loses nothing it acknowledged."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from speechbandit import Learner
from speechbandit.ledger import TornRecordWarning, replay

KILLS = 100

# A "zygote" imports everything once, then forks one worker per round, so a
# round costs a fork, not an interpreter start. The worker resumes the store,
# decides and rewards in a loop and reports each call only after it returned.
# Reports are single os.write calls to a pipe (atomic below PIPE_BUF).
CHILD = r"""
import os, sys
import numpy as np
from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling

path, out = sys.argv[1], sys.stdout.fileno()

def work(round_no):
    rng = np.random.default_rng(round_no)
    policy = ColdStart(
        ThompsonSampling(SPEECH_ARMS, half_life=600.0, seed=1), pulls_per_arm=1, seed=2
    )
    learner = Learner.open(path, policy, robot_id=f"child-{round_no}")
    pending = learner.pending_ids()
    while True:
        decision = learner.decide({"round": round_no})
        os.write(out, f"D {decision.id}\n".encode())
        pending.append(decision.id)
        if rng.random() < 0.75:
            did = pending.pop(int(rng.integers(len(pending))))
            value = float(rng.integers(0, 3)) / 2
            learner.reward(did, value, source="observers")
            os.write(out, f"R {did} R_u {value!r}\n".encode())
            if rng.random() < 0.3:
                rating = int(rng.integers(1, 8))
                learner.reward(did, rating, signal="rating")
                os.write(out, f"R {did} rating {float(rating)!r}\n".encode())

for line in sys.stdin:
    round_no = int(line)
    pid = os.fork()
    if pid == 0:
        try:
            work(round_no)
        except BaseException:
            import traceback
            traceback.print_exc()
        finally:
            os._exit(1)
    os.write(out, f"pid {pid}\n".encode())
    os.waitpid(pid, 0)
    os.write(out, f"dead {pid}\n".encode())
"""


class _Lines:
    """Reads whole lines from a pipe, with a deadline."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.buffer = b""

    def until(self, deadline: float, stop: str | None = None, count: int = 0) -> list[str]:
        """Lines until one starts with ``stop`` (included), ``count`` lines, or ``deadline``."""
        lines: list[str] = []
        while True:
            while b"\n" in self.buffer:
                raw, self.buffer = self.buffer.split(b"\n", 1)
                lines.append(raw.decode())
                if stop is not None and lines[-1].startswith(stop):
                    return lines
                if count and len(lines) >= count:
                    return lines
            timeout = deadline - time.monotonic()
            if timeout <= 0:
                if stop is not None:
                    raise AssertionError(f"no {stop!r} line from the child in time")
                return lines
            ready, _, _ = select.select([self.fd], [], [], timeout)
            if ready:
                chunk = os.read(self.fd, 1 << 16)
                if not chunk:
                    raise AssertionError("the child process died")
                self.buffer += chunk


def _check_store(path: Path, decided: set[str], rewarded: dict[tuple[str, str], float]) -> int:
    """Every acknowledged call is in the store, and the rebuilt posterior equals a replay."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TornRecordWarning)
        with Learner.open(path, readonly=True) as learner:
            stored = set(learner.decision_ids())
            assert decided <= stored, f"lost decisions: {sorted(decided - stored)[:3]}"
            for (did, name), value in rewarded.items():
                reward = learner.decision(did).rewards.get(name)
                assert reward is not None and reward.value == value, (did, name)
            live = learner.posteriors()
        rebuilt = replay(path)
    assert {arm.name: rebuilt.posterior(arm) for arm in rebuilt.arms} == live  # type: ignore[attr-defined]
    assert all(issubclass(w.category, TornRecordWarning) for w in caught)
    return len(caught)


@pytest.mark.parametrize("suffix", [".db", ".jsonl"])
def test_sigkill_at_random_moments_loses_no_acknowledged_call(tmp_path: Path, suffix: str) -> None:
    """100 SIGKILLs mid-loop: acknowledged decisions and rewards survive, replay equals rebuild."""
    path = tmp_path / f"robot{suffix}"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    errors = (tmp_path / "child.err").open("wb")
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=errors,
        env=env,
    )
    assert child.stdin is not None and child.stdout is not None
    lines = _Lines(child.stdout.fileno())
    rng = np.random.default_rng(2024)
    decided: set[str] = set()
    rewarded: dict[tuple[str, str], float] = {}
    torn = 0
    try:
        for round_no in range(KILLS):
            child.stdin.write(f"{round_no}\n".encode())
            child.stdin.flush()
            reports = lines.until(time.monotonic() + 30.0, stop="pid ")
            pid = int(reports.pop().split()[1])
            if rng.random() < 0.2:  # while it opens the store and rebuilds
                reports += lines.until(time.monotonic() + float(rng.uniform(0.0, 0.01)))
            else:  # a few calls in, at a random moment of the next call
                reports += lines.until(time.monotonic() + 30.0, count=int(rng.integers(1, 10)))
                reports += lines.until(time.monotonic() + float(rng.uniform(0.0, 0.003)))
            os.kill(pid, signal.SIGKILL)
            reports += lines.until(time.monotonic() + 30.0, stop=f"dead {pid}")
            for report in reports[:-1]:
                kind, did, *rest = report.split()
                if kind == "D":
                    decided.add(did)
                else:
                    assert kind == "R", report
                    rewarded[(did, rest[0])] = float(rest[1])
            torn += _check_store(path, decided, rewarded)
    finally:
        child.kill()
        child.wait()
        child.stdin.close()
        child.stdout.close()
        errors.close()
    # The kills landed inside the loop, not only during start-up.
    trouble = (tmp_path / "child.err").read_text()  # torn-line warnings are expected there
    assert "Traceback" not in trouble, trouble
    assert len(decided) > KILLS and len(rewarded) > KILLS / 2
    print(f"{KILLS} kills, {len(decided)} decisions, {len(rewarded)} rewards, {torn} torn")
