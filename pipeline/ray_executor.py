"""The `ray` backend of pipeline.executor: one Ray task per item, gathered in input order.

Connects to `executor.ray.address` (`auto`: the cluster this machine is part of) or starts a
Ray on this machine with `executor.ray.num_cpus` CPUs, once per process. Every task is
submitted first and then gathered with one `ray.get`; `ray.wait` only drives the progress bar.

A task whose worker process dies is re-run by Ray up to `executor.max_retries` times (Ray's
retries of system failures); exceptions raised by the function are not retried. Each task runs
in the driver's working directory (stage paths are relative to the repository root) with the
same single-threaded settings as a local pool worker, so the bytes match the local backend.
Ray is an optional extra: `pip install 'ocra[ray]'`.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

from pipeline.executor_base import ExecutorParams, WorkerDied, _init_worker
from pipeline.progress import progress_bar

T = TypeVar("T")
R = TypeVar("R")

# environment a Ray worker needs before it imports anything (MuJoCo reads MUJOCO_GL at import;
# PYTHONHASHSEED fixes set/dict orders): passed to workers of a cluster we connect to
WORKER_ENV = ("MUJOCO_GL", "PYTHONHASHSEED", "OCRA_QUIET", "LP_NUM_THREADS", "OMP_NUM_THREADS")


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ImportError(
            "params.yaml executor.backend is 'ray' but Ray is not installed: "
            "pip install 'ocra[ray]' (or set executor.backend: local)"
        ) from None
    return ray


def connect(params: ExecutorParams):
    """The `ray` module, connected to the configured cluster (or a Ray started here)."""
    ray = _import_ray()
    if ray.is_initialized():
        return ray
    env = {k: os.environ[k] for k in WORKER_ENV if k in os.environ}
    runtime_env = {"env_vars": env} if env else None
    if params.ray.address is None:
        ray.init(num_cpus=params.ray.num_cpus or os.cpu_count() or 1, include_dashboard=False,
                 log_to_driver=False, runtime_env=runtime_env)
    else:
        ray.init(address=params.ray.address, log_to_driver=False, runtime_env=runtime_env)
    return ray


def _call_in(cwd: str, fn: Callable[[T], R], item: T) -> R:
    """Body of every task: the driver's working directory and a pool worker's thread settings."""
    _init_worker()
    if os.path.isdir(cwd) and os.getcwd() != cwd:
        os.chdir(cwd)
    return fn(item)


def ray_map(fn: Callable[[T], R], items: list[T], names: list[str], params: ExecutorParams,
            desc: str) -> list[R]:
    ray = connect(params)
    task = ray.remote(num_cpus=1, max_retries=params.max_retries, retry_exceptions=False)(_call_in)
    refs = [task.remote(os.getcwd(), fn, it) for it in items]
    with progress_bar(desc, total=len(refs)) as advance:
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            advance(len(done))
    try:
        return ray.get(refs)
    except ray.exceptions.RayTaskError as e:
        # the function raised: the item's own error (e.g. bad input), raised as the local backend would
        raise _cause(e) from None
    except ray.exceptions.RayError:
        raise _died(ray, refs, names, params, desc) from None


def _cause(err: Any) -> BaseException:
    cause = getattr(err, "cause", None)
    return cause if isinstance(cause, BaseException) else err


def _died(ray, refs: list, names: list[str], params: ExecutorParams, desc: str) -> WorkerDied:
    """Name every item whose worker died (all tasks are finished by now, so get() doesn't wait)."""
    lost, reasons = [], set()
    for ref, name in zip(refs, names):
        try:
            ray.get(ref, timeout=0)
        except ray.exceptions.RayTaskError:
            continue
        except ray.exceptions.RayError as e:
            lost.append(name)
            reasons.add(type(e).__name__)
    return WorkerDied(
        f"{desc}: the worker died on {', '.join(lost)} after {params.max_retries} retr"
        f"{'y' if params.max_retries == 1 else 'ies'} ({', '.join(sorted(reasons))}); "
        "re-run the stage (finished items are kept) or raise executor.max_retries")
