"""Ledger speed: a durable decision beside the disk's own cost, and opening a long log.

Run ``python benchmarks/ledger.py [EVENTS] [--no-replay]``; :func:`run` returns the rows
printed (``--no-replay`` leaves out the full ``replay()`` of the 10^6-event logs).
Scenarios (the ledger issue's targets):

``field-study episode, ledger CPU`` (issue 27 item 1)
    A fresh ``ColdStart(ThompsonSampling, pulls_per_arm=5)`` over the six
    SPEECH_ARMS (30 cold-start pulls), then 450 rounds of durable ``decide`` +
    ``reward`` on the paper's uniform R_u rates, the store on tmpfs
    (``/dev/shm``) so that fsync costs nothing and what is left is CPU:
    the CPU time of the calling thread per pair, mean and p99, on both
    backends. Beside it, interleaved in the same run, the policy's own work
    on the same episode: select + exact propensities + update of the same
    policy, no ledger. Target: ledger pair <= 2x the policy's own work.
``field-study episode, durable``
    The same episode on the default temporary folder (a real disk), each
    call fsynced. Beside it, in the same run and interleaved, the
    reference: two bare fsynced commits of the same bytes (the rows the
    learner wrote, inserted into an empty database of the same schema, or the
    same lines appended to a file). Target: p50 and p99 within 1.3x of it.
``where the time goes``
    The non-disk parts of one round, timed alone on the same policy states:
    propensities, posterior snapshot, choice, checkpoint (``to_dict``), JSON
    encoding and checksums.
``open 10^6 events`` (issue 27 item 2)
    ``Learner.open`` of a log of 10^6 events (decisions, each rewarded three
    decisions later, a checkpoint every 64th decision as a live learner
    writes them), on tmpfs, rebuilt exactly (checked against the live
    policy): JSON Lines <= 3 s, SQLite <= 1.5 s; and ``replay()`` of the same
    logs.
``open at 20,000 decisions``
    ``Learner.open`` of an SQLite store of 20,000 decisions (40,000 events)
    beside a raw read of its rows in the same run: ``SELECT *`` of every
    table (events, bodies, checkpoints), and of the events table alone.
    Target: open <= the raw read of every table.
"""

from __future__ import annotations

import os
import sqlite3
import tempfile
import time
import timeit
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from speechbandit import SPEECH_ARMS, ColdStart, Learner, ThompsonSampling, thompson_propensities
from speechbandit.arms import arm_to_dict
from speechbandit.ledger import open_store, replay
from speechbandit.ledger.events import (
    GENESIS,
    config_event,
    decision_event,
    encode_event,
    encode_line,
    reward_event,
    strict_dumps,
)
from speechbandit.ledger.ids import DecisionIds
from speechbandit.ledger.sqlite import SQLiteStore
from speechbandit.sim import paper_environment

Row = dict[str, Any]
RATES = dict(
    zip(
        [arm.name for arm in SPEECH_ARMS],
        paper_environment("R_u", "uniform").probabilities(0, {}),
        strict=True,
    )
)
ROUNDS = 450


def _policy(seed: int) -> ColdStart:
    return ColdStart(ThompsonSampling(SPEECH_ARMS, seed=seed), pulls_per_arm=5, seed=seed + 1)


def _episode(path: Path, seed: int) -> list[float]:
    """Seconds of decide + reward per round of one field-study episode."""
    rng = np.random.default_rng(seed)
    clock = time.perf_counter
    times = []
    with Learner.open(path, _policy(seed)) as learner:
        for visitor in range(30 + ROUNDS):
            start = clock()
            decision = learner.decide({"visitor": visitor})
            learner.reward(decision.id, float(rng.random() < RATES[decision.arm.name]))
            times.append(clock() - start)
    return times


def tmpfs() -> tuple[Path, str]:
    """A folder on tmpfs (``/dev/shm``) if there is one, and what it is."""
    shm = Path("/dev/shm")
    if shm.is_dir() and os.access(shm, os.W_OK):
        return Path(tempfile.mkdtemp(dir=shm, prefix="speechbandit-bench-")), "tmpfs /dev/shm"
    return Path(tempfile.mkdtemp(prefix="speechbandit-bench-")), "no tmpfs: a disk folder"


def _cpu_episode(path: Path, seed: int) -> list[float]:
    """CPU seconds (this thread's) of each durable decide + reward of one field-study episode."""
    rng = np.random.default_rng(seed)
    clock = time.thread_time
    times = []
    with Learner.open(path, _policy(seed), robot_id="bench") as learner:
        for visitor in range(30 + ROUNDS):
            start = clock()
            decision = learner.decide({"visitor": visitor})
            learner.reward(decision.id, float(rng.random() < RATES[decision.arm.name]))
            times.append(clock() - start)
    return times


def _policy_episode(seed: int) -> list[float]:
    """CPU seconds of the policy's own work per round: select, exact propensities, update."""
    rng = np.random.default_rng(seed)
    policy = _policy(seed)
    clock = time.thread_time
    times = []
    for visitor in range(30 + ROUNDS):
        context = {"visitor": visitor}
        start = clock()
        policy.propensities(context)
        arm = policy.select(context)
        policy.update(arm.name, float(rng.random() < RATES[arm.name]), context=context)
        times.append(clock() - start)
    return times


def ledger_cpu(repeats: int = 5) -> list[Row]:
    """Ledger CPU per durable decide + reward on tmpfs beside the policy's own work (issue 27)."""
    folder, where = tmpfs()
    try:
        times: dict[str, list[float]] = {"SQLite": [], "JSONL": [], "policy": []}
        for repeat in range(repeats):  # interleaved, so a busy moment hits all three
            times["SQLite"] += _cpu_episode(folder / f"cpu{repeat}.db", seed=repeat)
            times["JSONL"] += _cpu_episode(folder / f"cpu{repeat}.jsonl", seed=repeat)
            times["policy"] += _policy_episode(seed=repeat)
    finally:
        for item in folder.iterdir():
            item.unlink()
        folder.rmdir()
    own = float(np.mean(times["policy"])) * 1e6
    own_p99 = float(np.percentile(times["policy"], 99)) * 1e6
    rows: list[Row] = [
        {
            "name": "policy's own work per round (select + exact propensities + update), mean",
            "value": own,
            "unit": "us",
            "target": "",
            "note": f"CPU time of the thread; p99 {own_p99:.0f} us",
        }
    ]
    for name in ("SQLite", "JSONL"):
        mean = float(np.mean(times[name])) * 1e6
        p99 = float(np.percentile(times[name], 99)) * 1e6
        rows.append(
            {
                "name": f"{name} durable decide+reward CPU ({where}), mean",
                "value": mean,
                "unit": "us",
                "ratio": mean / own,
                "target": "ratio <= 2",
                "met": mean / own <= 2.0,
                "note": "ratio to the policy's own work in the same run",
            }
        )
        rows.append(
            {
                "name": f"{name} durable decide+reward CPU ({where}), p99",
                "value": p99,
                "unit": "us",
                "ratio": p99 / own_p99,
                "target": "",
                "note": "ratio to the policy's own p99",
            }
        )
    return rows


def _rows_written(path: Path) -> list[list[tuple[str, tuple[Any, ...]]]]:
    """The SQL inserts of each call the learner made, read back from its store."""
    db = sqlite3.connect(path)
    checkpoints = {row[0]: row for row in db.execute("SELECT * FROM checkpoints")}
    calls: list[list[tuple[str, tuple[Any, ...]]]] = []
    for row in db.execute(
        "SELECT e.*, b.body, b.crc FROM events e JOIN bodies b ON b.seq = e.seq ORDER BY e.seq"
    ):
        *event, body, body_crc = row
        inserts = [
            ("INSERT INTO events VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", tuple(event)),
            ("INSERT INTO bodies VALUES (?, ?, ?)", (event[0], body, body_crc)),
        ]
        if event[0] in checkpoints:
            inserts.append(
                ("INSERT INTO checkpoints VALUES (?, ?, ?, ?, ?)", checkpoints[event[0]])
            )
        calls.append(inserts)
    schema = [sql for (sql,) in db.execute("SELECT sql FROM sqlite_master WHERE sql IS NOT NULL")]
    db.close()
    return [schema, *calls]  # type: ignore[list-item]


def _bare_sqlite(path: Path, written: list[Any]) -> list[float]:
    """Seconds per round of two bare fsynced commits of the learner's rows."""
    schema, calls = written[0], written[2:]  # the config event is not part of a round
    db = sqlite3.connect(path, isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=FULL")
    for sql in schema:
        db.execute(sql)
    clock = time.perf_counter
    times = []
    for first in range(0, len(calls) - 1, 2):
        start = clock()
        for call in (calls[first], calls[first + 1]):
            db.execute("BEGIN IMMEDIATE")
            for sql, values in call:
                db.execute(sql, values)
            db.execute("COMMIT")
        times.append(clock() - start)
    db.close()
    return times


def _bare_jsonl(path: Path, lines: list[bytes]) -> list[float]:
    """Seconds per round of two bare fsynced appends of the learner's lines."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    clock = time.perf_counter
    times = []
    for first in range(1, len(lines) - 1, 2):
        start = clock()
        for line in (lines[first], lines[first + 1]):
            os.write(fd, line)
            os.fsync(fd)
        times.append(clock() - start)
    os.close(fd)
    return times


def durable_episodes(folder: Path, repeats: int = 3) -> list[Row]:
    """decide + reward on both backends beside the bare commits of the same bytes."""
    rows: list[Row] = []
    for suffix, name in ((".db", "SQLite"), (".jsonl", "JSONL")):
        learner_times: list[float] = []
        bare_times: list[float] = []
        for repeat in range(repeats):  # interleaved: learner, bare, learner, bare...
            path = folder / f"episode{repeat}{suffix}"
            learner_times += _episode(path, seed=repeat)
            bare = folder / f"bare{repeat}{suffix}"
            if suffix == ".db":
                bare_times += _bare_sqlite(bare, _rows_written(path))
            else:
                bare_times += _bare_jsonl(bare, path.read_bytes().splitlines(keepends=True))
        for q in (50, 99):
            mine = float(np.percentile(learner_times, q)) * 1e3
            disk = float(np.percentile(bare_times, q)) * 1e3
            rows.append(
                {
                    "name": f"{name} field-study episode, decide+reward p{q}",
                    "value": mine,
                    "unit": "ms",
                    "ratio": mine / disk,
                    "target": "",
                    "note": f"two bare fsynced commits of the same bytes: {disk:.3f} ms",
                }
            )
        rows.append(
            {
                "name": f"{name} field-study episode, decide+reward mean",
                "value": float(np.mean(learner_times)) * 1e3,
                "unit": "ms",
                "ratio": float(np.mean(learner_times) / np.mean(bare_times)),
                "target": "",
                "note": f"bare: {float(np.mean(bare_times)) * 1e3:.3f} ms",
            }
        )
    for item in rows:
        if item["name"].startswith("SQLite") and not item["name"].endswith("mean"):
            item["target"] = "ratio <= 1.3"
            item["met"] = item["ratio"] <= 1.3
    return rows


def _mean_us(call: Callable[[], object], number: int = 300) -> float:
    return min(timeit.repeat(call, number=number, repeat=3)) / number * 1e6


def where_the_time_goes() -> list[Row]:
    """The non-disk parts of a round, each timed alone on a mid-episode policy."""
    policy = _policy(5)
    rng = np.random.default_rng(5)
    for _ in range(120):  # mid-episode: past the cold start, posteriors still moving
        arm = policy.select()
        policy.update(arm, float(rng.random() < RATES[arm.name]), timestamp=0.0)
    inner = policy.policy
    checkpoint = policy.to_dict()
    ids = DecisionIds(node=1)
    spec = arm_to_dict(SPEECH_ARMS[0])
    shares = policy.propensities()

    def event() -> dict[str, Any]:
        return decision_event(
            1.7e9,
            "bench",
            decision_id=ids.next(1.7e9),
            arm="SC",
            arm_spec=spec,
            context={"visitor": 3},
            propensities=shares,
            policy=policy.name,
            policy_config=policy.config(),
            posteriors={k: [b.alpha, b.beta] for k, b in inner.posteriors().items()},
            cold_start=False,
            learn_from="R_u",
            allowed=None,
            checkpoint=checkpoint,
        )

    built = event()
    plain = {key: value for key, value in built.items() if key != "checkpoint"}
    parts = {
        "propensities (exact quadrature)": lambda: policy.propensities(),
        "posterior snapshot": lambda: inner.posteriors(),
        "choice (select)": lambda: ThompsonSampling.select(inner),
        "policy checkpoint (to_dict)": lambda: policy.to_dict(),
        "decision event built": event,
        "JSON of the event (orjson if installed)": lambda: encode_event(plain),
        "JSON of the event, stdlib": lambda: strict_dumps(plain),
        "JSON of the checkpoint (stdlib, every 64th)": lambda: strict_dumps(checkpoint),
        "JSON line with chain link and CRC (JSONL)": lambda: encode_line(plain, 7, GENESIS),
        "rows with chain link and CRCs (SQLite)": lambda: SQLiteStore._prepare(7, GENESIS, plain),
    }
    return [
        {"name": f"  {name}", "value": _mean_us(call), "unit": "us", "target": ""}
        for name, call in parts.items()
    ]


def bulk_store(path: Path, events: int = 1_000_000, delay: int = 3) -> dict[str, Any]:
    """Write ``events`` events (decisions, each rewarded ``delay`` decisions later) in bulk.

    The bulk path skips the per-decision propensity quadrature and the
    per-call fsync; like a live learner it writes a checkpoint with every
    64th decision (and with the last one, so that the rebuilt state is known
    without replaying choices). Returns the policy state a rebuild must reach.
    """
    policy = ThompsonSampling(SPEECH_ARMS, seed=3)
    rng = np.random.default_rng(3)
    ids = DecisionIds(node=1)
    robot = "bench"
    arms = {arm.name: arm_to_dict(arm) for arm in SPEECH_ARMS}
    config = policy.config()
    shares = {arm.name: 1 / 6 for arm in SPEECH_ARMS}
    settings = {"learn_from": "R_u", "reward_timeout": None, "timeout_outcome": "no_reward"}
    store = open_store(path)
    batch: list[dict[str, Any]] = [
        config_event(
            0.0,
            robot,
            reason="created",
            policy=policy.name,
            policy_config=config,
            settings=settings,
            checkpoint=policy.to_dict(),
        )
    ]
    waiting: list[tuple[str, str]] = []
    written = 1
    decisions = (events - 1 + delay) // 2
    clock = 1_700_000_000.0

    def rewarded(did: str, name: str, value: float) -> dict[str, Any]:
        policy.update(name, value, context={"visitors": 2}, timestamp=clock)
        return reward_event(
            clock, robot, decision_id=did, arm=name, signal="R_u", value=value, source=None,
            learn=True,
        )  # fmt: skip

    for number in range(decisions):
        clock += 1.0
        arm = policy.select()
        did = ids.next(clock)
        last = number == decisions - 1 or number % 64 == 63
        batch.append(
            decision_event(
                clock,
                robot,
                decision_id=did,
                arm=arm.name,
                arm_spec=arms[arm.name],
                context={"visitors": 2},
                propensities=shares,
                policy=policy.name,
                policy_config=config,
                posteriors={},
                cold_start=False,
                learn_from="R_u",
                allowed=None,
                checkpoint=policy.to_dict() if last else None,
            )
        )
        written += 1
        waiting.append((did, arm.name))
        if len(waiting) > delay and written < events:
            did, name = waiting.pop(0)
            batch.append(rewarded(did, name, float(rng.random() < 0.5)))
            written += 1
        if len(batch) >= 20_000:
            store.append(batch)
            batch = []
    while written < events and waiting:
        did, name = waiting.pop(0)
        clock += 1.0
        batch.append(rewarded(did, name, 1.0))
        written += 1
    store.append(batch)
    store.close()
    return {"state": policy.to_dict(), "events": written}


def replays(folder: Path, events: int, *, full_replay: bool = True) -> list[Row]:
    """Time Learner.open (checkpoint + tail) and a full replay on bulk stores of both kinds."""
    rows = []
    for suffix, name, target in ((".db", "SQLite", "<= 1.5"), (".jsonl", "JSONL", "<= 3")):
        path = folder / f"bulk{suffix}"
        built = bulk_store(path, events)
        size = path.stat().st_size
        start, cpu = time.perf_counter(), time.process_time()
        with Learner.open(path, readonly=True) as learner:
            elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
            if learner.policy.to_dict() != built["state"]:
                raise AssertionError(f"{name}: the rebuilt policy differs from the live one")
            count = len(learner)
        rows.append(
            {
                "name": f"{name} open: {built['events']:.0e} events ({count} decisions), exact",
                "value": elapsed,
                "unit": "s",
                "target": target,
                "note": f"CPU time {cpu:.2f} s; {size / 1e6:.0f} MB on tmpfs",
            }
        )
        if not full_replay:
            continue
        start = time.perf_counter()
        rebuilt = replay(path)
        elapsed = time.perf_counter() - start
        expected = ThompsonSampling.from_dict(built["state"])
        if rebuilt.posteriors() != expected.posteriors():  # type: ignore[attr-defined]
            raise AssertionError(f"{name}: the replayed posteriors differ")
        rows.append(
            {
                "name": f"{name} replay(): every reward from the start, whole events parsed",
                "value": elapsed,
                "unit": "s",
                "target": "",
            }
        )
        quick = _quick_check(path) if suffix == ".db" else None
        if quick is not None:
            rows.append(
                {
                    "name": "SQLite PRAGMA quick_check of the same store (not run on open)",
                    "value": quick,
                    "unit": "s",
                    "target": "",
                }
            )
    return rows


def _raw_read(path: Path, tables: tuple[str, ...]) -> float:
    """Seconds to read every row of ``tables`` into Python (a fresh connection)."""
    start = time.perf_counter()
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    for table in tables:
        db.execute(f"SELECT * FROM {table}").fetchall()
    db.close()
    return time.perf_counter() - start


def open_beside_raw_read(folder: Path, decisions: int = 20_000, repeats: int = 5) -> list[Row]:
    """Opening an SQLite store of ``decisions`` decisions beside a raw read of its rows."""
    path = folder / "twenty.db"
    built = bulk_store(path, 2 * decisions)
    opens, everything, events = [], [], []
    for _ in range(repeats):  # interleaved; the best of each (the least disturbed)
        start = time.perf_counter()
        with Learner.open(path, readonly=True) as learner:
            opens.append(time.perf_counter() - start)
            if learner.policy.to_dict() != built["state"]:
                raise AssertionError("the rebuilt policy differs from the live one")
        everything.append(_raw_read(path, ("events", "bodies", "checkpoints")))
        events.append(_raw_read(path, ("events",)))
    best, raw, compact = min(opens), min(everything), min(events)
    return [
        {
            "name": f"SQLite open: {decisions:,} decisions ({built['events']:,} events)",
            "value": best * 1e3,
            "unit": "ms",
            "ratio": best / raw,
            "target": "ratio <= 1",
            "met": best <= raw,
            "note": f"raw read of every row of every table {raw * 1e3:.1f} ms "
            f"(of the events table alone {compact * 1e3:.1f} ms; ratio {best / compact:.2f})",
        }
    ]


def _quick_check(path: Path) -> float:
    db = sqlite3.connect(path)
    start = time.perf_counter()
    db.execute("PRAGMA quick_check").fetchall()
    elapsed = time.perf_counter() - start
    db.close()
    return elapsed


def cpu_reference(repeat: int = 2000) -> Row:
    """CPU time of the six-arm exact propensities: how fast this machine is right now.

    On the idle machine of docs/benchmarks.md it took 33 us; the ratio says
    how much slower the CPU is in this run (shared, loaded), so CPU times
    above can be read against an idle machine's.
    """
    alpha, beta = np.ones(6), np.ones(6)
    start = time.process_time()
    for _ in range(repeat):
        thompson_propensities(alpha, beta)
    value = (time.process_time() - start) / repeat * 1e6
    return {
        "name": "CPU reference: exact propensities (1,1) x 6, CPU time",
        "value": value,
        "unit": "us",
        "ratio": value / 33.0,
        "target": "",
        "note": "33 us on the idle machine; ratio = slowdown of this run",
    }


def propensities(samples: int = 1_000_000) -> list[Row]:
    """Time thompson_propensities for six arms; its error against a Monte Carlo estimate."""
    alpha = np.array([3.0, 12.0, 7.5, 20.0, 1.0, 9.0])
    beta = np.array([5.0, 6.0, 7.5, 11.0, 1.0, 4.0])
    repeat = 2000
    timings = timeit.repeat(lambda: thompson_propensities(alpha, beta), number=repeat, repeat=5)
    seconds = min(timings)
    exact = thompson_propensities(alpha, beta)
    rng = np.random.default_rng(12345)
    draws = rng.beta(alpha, beta, size=(samples, alpha.size))
    estimate = np.bincount(draws.argmax(axis=1), minlength=alpha.size) / samples
    error = float(np.abs(exact - estimate).max())
    standard = float(np.sqrt(exact * (1 - exact) / samples).max())
    return [
        {
            "name": f"exact propensities, six arms (max |exact - MC| {error:.1e})",
            "value": seconds / repeat * 1e6,
            "unit": "us",
            "target": "<= 50",
        },
        {
            "name": f"  max |exact - Monte Carlo| ({samples:.0e} draws; MC s.e. {standard:.1e})",
            "value": error,
            "unit": "",
            "target": "",
        },
    ]


def run(events: int = 1_000_000, *, full_replay: bool = True) -> list[Row]:
    """Every measurement, as rows of name, value, unit and target."""
    rows = [cpu_reference(), *ledger_cpu()]
    with tempfile.TemporaryDirectory() as name:
        rows += durable_episodes(Path(name))
    rows.append({"name": "where the time goes (one round, not the disk):", "value": 0.0,
                 "unit": "", "target": ""})  # fmt: skip
    rows += where_the_time_goes()
    folder, where = tmpfs()
    try:
        rows += open_beside_raw_read(folder)
        rows += replays(folder, events, full_replay=full_replay)
    finally:
        for item in folder.iterdir():
            item.unlink()
        folder.rmdir()
    return [*rows, cpu_reference(), *propensities()]


def main() -> None:
    """Print the table (``ledger.py [EVENTS] [--no-replay]``)."""
    import sys

    events = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    rows = run(events, full_replay="--no-replay" not in sys.argv)
    width = max(len(row["name"]) for row in rows)
    print(f"{'measurement':<{width}}  {'value':>10}  {'unit':<4}  {'ratio':>5}  target  note")
    for row in rows:
        ratio = "" if row.get("ratio") is None else f"{row['ratio']:.2f}"
        print(
            f"{row['name']:<{width}}  {row['value']:>10.4g}  {row['unit']:<4}  {ratio:>5}  "
            f"{row['target']:<6}  {row.get('note', '')}"
        )


if __name__ == "__main__":
    main()
