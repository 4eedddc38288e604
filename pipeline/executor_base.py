"""What both executors share: the `executor` params section, the worker-died error, worker setup.

pipeline.executor (the local pool, and the dispatch) and pipeline.ray_executor import this
module; neither imports the other at module level, so there is no import circle.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section


@dataclass(frozen=True)
class RayParams:
    # None: start a Ray on this machine for the stage; "auto": the cluster this machine belongs
    # to; "ray://head:10001": a remote cluster through Ray Client. The data folders must be at
    # the same paths on every node (a shared filesystem), relative to the same working directory.
    address: str | None = None
    # CPUs of a Ray started here (None: every core); ignored when connecting to a cluster
    num_cpus: int | None = None

    def __post_init__(self) -> None:
        if self.num_cpus is not None and self.num_cpus < 1:
            raise ValueError(f"ray.num_cpus must be at least 1, got {self.num_cpus}")
        if self.address is not None and self.num_cpus is not None:
            raise ValueError("ray.num_cpus applies only to a Ray started here: set address or num_cpus, not both")


@section("executor")
@dataclass(frozen=True)
class ExecutorParams:
    backend: Literal["local", "ray"] = "local"
    # ray: how many times an item whose worker died is re-run before the stage fails naming it
    max_retries: int = 2
    ray: RayParams = field(default_factory=RayParams)

    def __post_init__(self) -> None:
        if self.max_retries < 0:
            raise ValueError(f"max_retries must be 0 or more, got {self.max_retries}")


class WorkerDied(RuntimeError):
    """A worker process died before finishing some items; the message names them."""


def _init_worker(parent_pid: int | None = None) -> None:
    """A worker's setup. `parent_pid` (the local pool's process): die with it, see below."""
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    # Several processes on 2 cores: keep each single-threaded so they don't oversubscribe.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _die_with_parent(parent_pid: int) -> None:
    """Linux: this worker gets SIGTERM when the stage process that started it dies. Otherwise a
    worker outlives a killed stage (an interrupted `dvc repro` kills the stage, not its pool)
    and goes on writing into the stage's outputs: two orphaned training workers once ran for an
    hour after such an interrupt and rewrote a run folder that DVC had just restored."""
    import ctypes
    import signal
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)
