"""Console speed: a poll, a rating and a vote over real HTTP (uvicorn on loopback).

Run ``python benchmarks/console.py``; :func:`run` returns the rows printed. Each
rating writes two fsynced rewards; the second vote of three sends the majority (one
fsynced reward). Side by side: the same calls on :class:`Console` without HTTP, so the
difference is Starlette, uvicorn and the HTTP client. There is no target in the issue;
a tablet polls every 1.5 s and a visitor taps once a minute or so.
"""

from __future__ import annotations

import re
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx2
import numpy as np

from speechbandit import SPEECH_ARMS, Learner, ThompsonSampling
from speechbandit.console import (
    Console,
    DeviceRegistry,
    Limits,
    create_app,
    registry_path,
    serve_in_thread,
)

Row = dict[str, Any]
UNLIMITED = Limits(request=(1e9, 1e9), post=(1e9, 1e9), login=(1e9, 1e9))


def _percentiles(name: str, samples: list[float]) -> list[Row]:
    return [
        {"name": f"{name} p{q}", "value": float(np.percentile(samples, q)) * 1e3, "unit": "ms"}
        for q in (50, 99)
    ]


def _login(base: str, token: str, page: str) -> tuple[httpx2.Client, str]:
    client = httpx2.Client(base_url=base)
    client.post("/login", data={"token": token}, follow_redirects=True)
    match = re.search(r'name="csrf" content="([0-9a-f]+)"', client.get(page).text)
    assert match is not None
    return client, match.group(1)


def over_http(folder: Path, suffix: str, rounds: int = 200) -> list[Row]:
    """p50/p99 of GET /api/encounter, POST /api/rate and POST /api/vote."""
    path = folder / f"http{suffix}"
    executor = ThreadPoolExecutor(max_workers=1) if suffix == ".db" else None
    policy = ThompsonSampling(SPEECH_ARMS, seed=1)
    if executor is not None:
        learner = executor.submit(Learner.open, path, policy).result()
    else:
        learner = Learner.open(path, policy)
    console = Console(learner, executor=executor)
    registry = DeviceRegistry(registry_path(path))
    tokens = {"tablet": registry.add("tablet", "tablet")}
    tokens.update({name: registry.add(name, "observer") for name in ("a", "b", "c")})
    handle = serve_in_thread(create_app(console, registry, limits=UNLIMITED), "127.0.0.1", 0)
    polls, rates, votes = [], [], []
    try:
        tablet, tablet_csrf = _login(handle.url, tokens["tablet"], "/tablet")
        observers = [_login(handle.url, tokens[name], "/observe") for name in ("a", "b", "c")]
        for _ in range(rounds):
            did = console.call(lambda: learner.decide().id)
            start = time.perf_counter()
            assert tablet.get("/api/encounter").json()["open"]
            polls.append(time.perf_counter() - start)
            start = time.perf_counter()
            response = tablet.post(
                "/api/rate", data={"decision": did, "rating": "6", "csrf": tablet_csrf}
            )
            rates.append(time.perf_counter() - start)
            assert response.status_code == 200
            for client, csrf in observers[:2]:
                start = time.perf_counter()
                response = client.post(
                    "/api/vote", data={"decision": did, "vote": "success", "csrf": csrf}
                )
                votes.append(time.perf_counter() - start)
                assert response.status_code == 200
        for client, _ in [(tablet, ""), *observers]:
            client.close()
    finally:
        handle.stop()
        if executor is not None:
            executor.submit(learner.close).result()
            executor.shutdown()
        else:
            learner.close()
    name = "SQLite" if suffix == ".db" else "JSONL"
    return (
        _percentiles(f"{name} HTTP GET /api/encounter", polls)
        + _percentiles(f"{name} HTTP POST /api/rate (2 rewards)", rates)
        + _percentiles(f"{name} HTTP POST /api/vote (1 of 2 sends)", votes)
    )


def direct(folder: Path, suffix: str, rounds: int = 200) -> list[Row]:
    """The same calls on Console, in the opening thread, without HTTP."""
    path = folder / f"direct{suffix}"
    rates, votes = [], []
    with Learner.open(path, ThompsonSampling(SPEECH_ARMS, seed=1)) as learner:
        console = Console(learner)
        for _ in range(rounds):
            did = learner.decide().id
            start = time.perf_counter()
            console.rate("tablet", did, "6")
            rates.append(time.perf_counter() - start)
            for name in ("a", "b"):
                start = time.perf_counter()
                console.vote(name, did, True)
                votes.append(time.perf_counter() - start)
    name = "SQLite" if suffix == ".db" else "JSONL"
    return _percentiles(f"{name} Console.rate, no HTTP", rates) + _percentiles(
        f"{name} Console.vote, no HTTP", votes
    )


def run(rounds: int = 200) -> list[Row]:
    """Every measurement, as rows of name, value and unit."""
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        rows: list[Row] = []
        for suffix in (".db", ".jsonl"):
            rows += over_http(folder, suffix, rounds) + direct(folder, suffix, rounds)
    return rows


def main() -> None:
    """Print the table."""
    rows = run()
    width = max(len(row["name"]) for row in rows)
    print(f"{'measurement':<{width}}  {'value':>8}  unit")
    for row in rows:
        print(f"{row['name']:<{width}}  {row['value']:>8.3g}  {row['unit']}")


if __name__ == "__main__":
    main()
