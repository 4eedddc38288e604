"""Runs per-episode work inside a stage: a local process pool (default) or Ray tasks.

`executor.backend` in params.yaml picks the engine: `local` maps over a process pool, one
worker per core; `ray` submits one Ray task per item to a running cluster
(`executor.ray.address`, e.g. `auto`) or to a Ray started on this machine
(pipeline/ray_executor.py). Either way results come back in input order whatever order the
workers finish in, so artifacts and metrics do not depend on scheduling or on the backend.
`workers=1` runs inline (debuggers, tests, GL contexts). Local workers start with `spawn` so
each creates its own GL context / torch threads cleanly.

A map with fewer items than workers (one episode added to a task) runs its lone item inline,
and `threads_per_item()` then says how many cores that item may use (every worker's), so a
stage can spread the episode's own work over them (trajectories: its normals). Otherwise it is
1: a worker per core already fills them. What a stage does with it must not change its bytes,
which rules out torch's threads (tactile_forces: ~1e-9 apart) and tactile_flow's pads at once
(docs/tactile.md: the pads share one DIS object, and it carries state from one to the next).

A worker process that dies (killed, out of memory, a crash in native code) fails the map with
`WorkerDied`, which names the items that did not finish; Ray first re-runs such an item up to
`executor.max_retries` times. An exception raised by `fn` itself is never retried: it is the
item's own error (bad input) and is raised as is.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from pipeline.config import load_section, params_path
from pipeline.executor_base import ExecutorParams, RayParams, WorkerDied, _init_worker  # noqa: F401 (public here)
from pipeline.progress import progress_bar

T = TypeVar("T")
R = TypeVar("R")


_threads_per_item = 1  # set while a map runs a lone item inline with cores to spare


def threads_per_item() -> int:
    """Cores the item being processed may use: the map's workers for a lone item, else 1."""
    return _threads_per_item


def default_workers() -> int:
    env = os.environ.get("OCRA_WORKERS")
    return max(1, int(env)) if env else max(1, os.cpu_count() or 1)


def configured_executor() -> ExecutorParams:
    """The executor section of params.yaml; the defaults (local) where there is no params file."""
    if not params_path().is_file():
        return ExecutorParams()
    return load_section("executor")


def run_map(
    fn: Callable[[T], R],
    items: Sequence[T],
    workers: int | None = None,
    desc: str = "episodes",
    names: Sequence[str] | None = None,
    executor: ExecutorParams | None = None,
) -> list[R]:
    """Apply fn to every item with a progress bar; fn must be a module-level function.

    `names` label the items in errors (default: their index); `executor` overrides params.yaml's
    section. An explicit `workers=1` always runs inline, whatever the backend.
    """
    items = list(items)
    names = [str(n) for n in names] if names is not None else [f"item {i}" for i in range(len(items))]
    if len(names) != len(items):
        raise ValueError(f"run_map: {len(names)} names for {len(items)} items")
    if not items:
        return []
    executor = executor or configured_executor()
    if executor.backend == "ray" and workers != 1:
        from pipeline.ray_executor import ray_map

        return ray_map(fn, items, names, executor, desc)
    wanted = default_workers() if workers is None else workers
    workers = min(wanted, len(items))
    return _local_map(fn, items, names, workers, desc, threads=max(1, wanted // len(items)))


def _local_map(fn: Callable[[T], R], items: list[T], names: list[str], workers: int, desc: str,
               threads: int = 1) -> list[R]:
    global _threads_per_item
    results: list[Any] = [None] * len(items)
    with progress_bar(desc, total=len(items)) as advance:
        if workers <= 1:
            _threads_per_item = threads
            try:
                for i, it in enumerate(items):
                    results[i] = fn(it)
                    advance()
            finally:
                _threads_per_item = 1
            return results
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(os.getpid(),)) as pool:
            futures = {pool.submit(fn, it): i for i, it in enumerate(items)}
            finished: set[int] = set()
            try:
                for fut in as_completed(futures):
                    results[futures[fut]] = fut.result()
                    finished.add(futures[fut])
                    advance()
            except BrokenProcessPool:
                lost = [names[i] for i in sorted(set(range(len(items))) - finished)]
                raise WorkerDied(f"{desc}: a worker process died; unfinished: {', '.join(lost)} "
                                 "(re-run the stage: finished items are kept)") from None
    return results

