"""Chunks of replications, run in this process or on spawned worker processes.

The vectorised runners (context-free and contextual) split a simulation into
chunks of replications with their own seeds; this runs them in order on one
core, or on ``workers`` processes, and reports progress either way. The result
is the same for any number of workers: each chunk's seed fixes it.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

import numpy as np

__all__ = ["run_chunks"]

T = TypeVar("T")
Progress = Callable[[float], None]


def _worker_id(pause: float) -> int:
    time.sleep(pause)
    return os.getpid()


def run_chunks(
    run_chunk: Callable[..., T],
    job: Any,
    sizes: list[int],
    seeds: list[np.random.SeedSequence],
    workers: int,
    progress: Progress | None,
) -> list[T]:
    """``run_chunk(job, size, seed, report)`` for every chunk, in chunk order."""
    replications = sum(sizes)
    if workers == 1 or len(sizes) == 1:
        chunks: list[T] = []
        done = 0
        for size, seed in zip(sizes, seeds, strict=True):
            report = None
            if progress is not None:

                def report(fraction: float, done: int = done, size: int = size) -> None:
                    progress((done + fraction * size) / replications)

            chunks.append(run_chunk(job, size, seed, report))
            done += size
            if progress is not None:
                progress(done / replications)
        return chunks
    # Spawned (not forked) workers: safe whatever threads the caller runs.
    context = multiprocessing.get_context("spawn")
    results: dict[int, T] = {}
    processes = min(workers, len(sizes))
    with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
        # Wait until every worker is up, so chunks are shared from the start.
        for _ in range(5):
            if len(set(pool.map(_worker_id, [0.05] * processes))) == processes:
                break
        futures = {
            pool.submit(run_chunk, job, size, seed): i
            for i, (size, seed) in enumerate(zip(sizes, seeds, strict=True))
        }
        done = 0
        for future in as_completed(futures):
            i = futures[future]
            results[i] = future.result()
            done += sizes[i]
            if progress is not None:
                progress(done / replications)
    return [results[i] for i in range(len(sizes))]
