"""A policy's predictions in a child process, so the control loop and the prediction share no
interpreter lock.

    worker = prediction_process(policy, nice)  # None: the policy was not loaded from a folder
    worker.submit(window, seed)                # returns at once
    actions, compute_ms = worker.result()      # blocks until the chunk is there

Why a process: a prediction in a thread of the loop's own process runs ~370 small tensor calls
from Python per denoising step, and between them it needs the interpreter lock. Whenever the
loop's thread runs Python (the simulator's physics loop, numpy-heavy perception), the worker
gets the lock back only at the interpreter's switch interval: measured here, a prediction that
takes 91 ms alone took 4.4 s beside a pure-Python loop (1 ms switch interval) and ~130 ms
beside the simulated world's stepping, which made chunks late. In a child process it has its
own interpreter; at a low priority (``nice``) it mostly takes the core time the loop leaves
idle, including the idle core during a control step. It still shares the machine's cores and
caches: steps that overlap a prediction ran slower, and on a busy machine a niced child can be
starved until its chunk is late (docs/status.md, issue 18).

The child loads the same export with the same runtime (deploy.policy_files.load_frozen) and the
parent's torch thread count, and runs exactly ``policy.predict(window, seed=seed)``: the same
actions as in the parent, bit for bit. One child per (export, runtime, threads, niceness) is
kept for the life of the process (the evaluate stage runs many trials per worker; a child costs
a few seconds to start) and closed at exit. A child that dies or fails is named with its export
and its error; it is never replaced silently mid-trial.
"""

from __future__ import annotations

import atexit
import multiprocessing as mp
import os
import time
import traceback
from pathlib import Path

import numpy as np

START_TIMEOUT_S = 120.0  # importing torch and loading the programs on a busy machine


class PredictionProcessError(RuntimeError):
    """The prediction process failed to start, failed a prediction, or died."""


def _serve(conn, path: str, eager: bool, threads: int, nice: int) -> None:
    """The child: load the policy, then answer (window, seed) requests until None."""
    try:
        import torch

        torch.set_num_threads(threads)
        if nice and hasattr(os, "nice"):
            os.nice(nice)
        from deploy.policy_files import load_frozen

        policy = load_frozen(path, eager=eager)
        conn.send(("ready", None))
    except BaseException:  # noqa: BLE001 - anything the parent must see, named
        conn.send(("error", traceback.format_exc()))
        return
    while True:
        try:
            request = conn.recv()
        except EOFError:  # the parent went away
            return
        if request is None:
            return
        window, seed = request
        try:
            t0 = time.perf_counter()
            actions = policy.predict(window, seed=seed)
            conn.send(("ok", (np.asarray(actions), (time.perf_counter() - t0) * 1000.0)))
        except BaseException:  # noqa: BLE001
            conn.send(("error", traceback.format_exc()))


class PredictionProcess:
    """One child process serving one export's predictions, one request at a time."""

    def __init__(self, path: str | Path, eager: bool = False, threads: int = 1, nice: int = 0) -> None:
        self.path = str(path)
        ctx = mp.get_context("spawn")  # a fork would copy the loop's threads and torch's state
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, self.path, eager, threads, nice),
                                 name=f"ocra-predict:{Path(self.path).name}", daemon=True)
        self._proc.start()
        child.close()
        self._busy = False
        if not self._conn.poll(START_TIMEOUT_S):
            self.close()
            raise PredictionProcessError(f"prediction process for {self.path}: not ready after {START_TIMEOUT_S:.0f} s")
        self._receive("start")

    def submit(self, window: dict, seed: int) -> None:
        if self._busy:
            raise PredictionProcessError(f"prediction process for {self.path}: a prediction is already running")
        try:
            self._conn.send((window, int(seed)))
        except (BrokenPipeError, OSError) as e:
            raise self._died(f"submit ({e})") from None
        self._busy = True

    def done(self) -> bool:
        return self._busy and self._conn.poll()

    def result(self) -> tuple[np.ndarray, float]:
        """(actions, the child's milliseconds for the prediction) of the submitted window."""
        if not self._busy:
            raise PredictionProcessError(f"prediction process for {self.path}: nothing submitted")
        self._busy = False
        return self._receive("prediction")

    @property
    def alive(self) -> bool:
        return self._proc.is_alive()

    def close(self) -> None:
        try:
            if self._proc.is_alive():
                self._conn.send(None)
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()

    def _receive(self, what: str):
        try:
            kind, payload = self._conn.recv()
        except (EOFError, OSError):
            raise self._died(what) from None
        if kind == "error":
            raise PredictionProcessError(f"prediction process for {self.path}: {what} failed:\n{payload}")
        return payload

    def _died(self, what: str) -> PredictionProcessError:
        self._proc.join(timeout=5)
        return PredictionProcessError(f"prediction process for {self.path} died during {what} "
                                      f"(exit code {self._proc.exitcode}); the trial cannot go on")


_WORKERS: dict[tuple, PredictionProcess] = {}


def prediction_process(policy, nice: int = 0) -> PredictionProcess | None:
    """The child process for a policy loaded from an export folder (deploy.policy_files.load_frozen
    records it), started on first use and kept; None for a policy that has no folder."""
    path = getattr(policy, "source_dir", None)
    if path is None:
        return None
    import torch

    key = (str(path), bool(getattr(policy, "loaded_eager", False)), torch.get_num_threads(), int(nice))
    worker = _WORKERS.get(key)
    if worker is not None and not worker.alive:
        worker.close()
        worker = None
    if worker is None:
        worker = _WORKERS[key] = PredictionProcess(key[0], eager=key[1], threads=key[2], nice=key[3])
    return worker


@atexit.register
def close_all() -> None:
    while _WORKERS:
        _WORKERS.popitem()[1].close()
