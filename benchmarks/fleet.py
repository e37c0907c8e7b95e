"""Fleet benchmarks: robots sharing one policy through a local redis-server.

Scenario: N robot processes on this machine (1, 4, 16), each deciding and
rewarding as fast as it can on its own SQLite ledger (WAL, synchronous=FULL)
with the paper's R_u rates, all on one fleet stream of a redis-server with
``appendfsync always`` on loopback. Measured:

- throughput: decide+reward pairs per second through the fleet (all robots
  deciding as fast as they can);
- propagation: from the moment ``Learner.reward`` returns on one robot to the
  moment every other robot has applied that reward to its posterior (p50,
  p99 over every reward of the run), with each robot deciding 10 times a
  second (a robot serves a visitor every half-minute or so; at full speed the
  figure measures the learner's lock, held through each fsync, not the fleet);
- overhead: the local durable decide+reward with and without a fleet
  configured, in one process, interleaved repeats (target: < 10% slower).

    python benchmarks/fleet.py [--seconds 3] [--robots 1 4 16]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from fleet_helpers import RedisServer  # noqa: E402

# Entries signed and checked, as a deployment should run (docs/fleet.md, Security).
os.environ.setdefault("SPEECHBANDIT_FLEET_KEY", "fleet-benchmark-key-0123456789abcdef")
from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling  # noqa: E402

RATES = dict(zip([a.name for a in SPEECH_ARMS], [0.29, 0.31, 0.47, 0.47, 0.26, 0.27], strict=True))


def robot(
    url: str, name: str, store: str, seconds: float, out: str, start_at: float, pace: float
) -> None:
    """One robot process: decide+reward until the end time; log acks and applies."""
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    applies: list[tuple[str, int, float]] = []
    acks: list[tuple[int, float]] = []

    def on_apply(events: list[Any]) -> None:
        now = time.time()
        applies.extend((event.robot, event.seq, now) for event in events)

    from speechbandit.fleet import open_learner

    learner = open_learner(
        store,
        ThompsonSampling(SPEECH_ARMS, seed=int(rng.integers(2**31))),
        fleet=url,
        fleet_name="bench",
        robot_id=name,
        on_apply=on_apply,
    )
    sync = learner._attached[0]
    for _ in range(5):  # warm up: the store's first writes, imports, the connection
        warm = learner.decide()
        learner.reward(warm.id, 1.0)
    sync.wait(timeout=60)
    applies.clear()
    Path(out + ".ready").touch()
    go = Path(out).parent / "go"
    while not go.exists():  # every robot imported and connected (a loaded machine is slow)
        time.sleep(0.01)
    start_at = float(go.read_text() or start_at)
    while time.time() < start_at:
        time.sleep(0.001)
    pairs = 0
    end = start_at + seconds
    while time.time() < end:
        decision = learner.decide()
        learner.reward(decision.id, float(rng.random() < RATES[decision.arm.name]))
        acks.append((sync.policy._seq, time.time()))
        pairs += 1
        if pace:
            time.sleep(max(0.0, start_at + pairs * pace - time.time()))
    sync.wait(timeout=30)
    time.sleep(0.5)  # let the others' last rewards arrive
    sync.wait(timeout=30)
    source = sync.policy.source
    learner.close()
    Path(out).write_text(
        json.dumps({"source": source, "pairs": pairs, "acks": acks, "applies": applies})
    )


def fleet_run(
    url: str, robots: int, seconds: float, folder: Path, pace: float = 0.0
) -> dict[str, float]:
    start_at = time.time() + 3.0 + 0.6 * robots  # every process imported and connected
    processes = []
    for i in range(robots):
        out = folder / f"r{robots}-{pace}-{i}.json"
        processes.append(
            (
                out,
                subprocess.Popen(
                    [
                        sys.executable,
                        __file__,
                        "--robot",
                        url,
                        f"r{robots}-{pace}-{i}",
                        str(folder / f"r{robots}-{pace}-{i}.db"),
                        str(seconds),
                        str(out),
                        str(start_at),
                        str(pace),
                    ]
                ),
            )
        )
    go = folder / "go"
    go.unlink(missing_ok=True)
    deadline = time.time() + 600
    while time.time() < deadline and not all(
        Path(str(out) + ".ready").exists() for out, _ in processes
    ):
        time.sleep(0.05)
    (folder / "go.tmp").write_text(repr(time.time() + 0.5))
    (folder / "go.tmp").replace(go)
    for _, process in processes:
        process.wait(timeout=seconds + 300)
    go.unlink()
    results = [json.loads(out.read_text()) for out, _ in processes]
    pairs = sum(r["pairs"] for r in results)
    latencies: list[float] = []
    if robots > 1:
        applied = {r["source"]: {(src, seq): at for src, seq, at in r["applies"]} for r in results}
        for r in results:
            others = [applied[o["source"]] for o in results if o is not r]
            for seq, acked in r["acks"]:
                times = [other.get((r["source"], seq)) for other in others]
                if all(t is not None for t in times):
                    latencies.append(max(times) - acked)  # type: ignore[type-var]
    return {
        "robots": robots,
        "pairs_per_second": pairs / seconds,
        "p50_ms": float(np.percentile(latencies, 50) * 1000) if latencies else float("nan"),
        "p99_ms": float(np.percentile(latencies, 99) * 1000) if latencies else float("nan"),
        "measured": len(latencies),
    }


def overhead(url: str, folder: Path, pairs: int = 300, repeats: int = 5) -> dict[str, float]:
    """decide+reward per pair on SQLite, without and with a fleet, interleaved repeats."""
    times: dict[str, list[float]] = {"alone": [], "fleet": []}
    for repeat in range(repeats):
        for mode in ("alone", "fleet"):
            path = folder / f"overhead-{mode}-{repeat}.db"
            options: dict[str, Any] = (
                {"fleet": url, "fleet_name": f"overhead-{repeat}", "robot_id": "solo"}
                if mode == "fleet"
                else {}
            )
            with Learner.open(
                path, ThompsonSampling(SPEECH_ARMS, seed=repeat), **options
            ) as learner:
                for _ in range(pairs):
                    begin = time.perf_counter()
                    decision = learner.decide()
                    learner.reward(decision.id, 1.0)
                    times[mode].append(time.perf_counter() - begin)
    alone, fleet = np.array(times["alone"]), np.array(times["fleet"])
    return {
        "alone_mean_ms": float(alone.mean() * 1000),
        "fleet_mean_ms": float(fleet.mean() * 1000),
        "alone_p99_ms": float(np.percentile(alone, 99) * 1000),
        "fleet_p99_ms": float(np.percentile(fleet, 99) * 1000),
        "ratio_mean": float(fleet.mean() / alone.mean()),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--robot", nargs=7, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.robot:
        url, name, store, seconds, out, start_at, pace = args.robot
        robot(url, name, store, float(seconds), out, float(start_at), float(pace))
        return 0
    if shutil.which("redis-server") is None:
        print("redis-server is not installed (scripts/setup installs it)")
        return 1
    folder = Path(tempfile.mkdtemp(prefix="fleet-bench-"))
    (folder / "redis").mkdir()
    server = RedisServer(folder / "redis")
    server.start()
    try:
        print(
            f"scenario: N robot processes, {args.seconds:g} s of decide+reward each, "
            f"SQLite ledgers, entries HMAC-signed, redis-server appendfsync always on loopback, "
            f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}"
        )
        print(
            "robots  pairs/s at full speed  | at 10 decisions/s per robot: p50 ms  p99 ms  rewards"
        )
        for n in args.robots:
            fast = fleet_run(server.url, n, args.seconds, folder)
            paced = fleet_run(server.url, n, args.seconds, folder, pace=0.1)
            print(
                f"{n:>6} {fast['pairs_per_second']:>22.0f}  | {'':>27}{paced['p50_ms']:>7.2f} "
                f"{paced['p99_ms']:>7.2f} {paced['measured']:>8}"
            )
        o = overhead(server.url, folder)
        print(
            f"local decide+reward, one process: alone {o['alone_mean_ms']:.3f} ms mean "
            f"(p99 {o['alone_p99_ms']:.3f}), with a fleet {o['fleet_mean_ms']:.3f} ms mean "
            f"(p99 {o['fleet_p99_ms']:.3f}): ratio {o['ratio_mean']:.3f} (target <= 1.10)"
        )
    finally:
        server.kill()
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
