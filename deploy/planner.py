"""Receding-horizon planning for the runner: the observation window, the policy's chunks and the
gripper targets they become.

    planner = ChunkPlanner(policy, o2g, horizon_params, rate_hz, data_fps)
    planner.push(step, T_world_object)      # one observation step (the policy's input keys)
    target = planner.next_target()          # GripperTarget for this control step
    planner.close()

The policy predicts a chunk from the last ``n_obs_steps`` observations; its object poses become
gripper targets through the grasp offset (deploy.control.ObjectToGripper). A control step
advances ``data_fps / rate_hz * horizon.playback_speed`` actions of the chunk (at least one),
so a chunk covers ``n_action_steps // stride`` control steps.

Asynchronous re-planning (``async_replan``, the runner's default), a fixed schedule in control
steps: the chunk predicted from the observation of step p is spliced in at step p + lead
(``horizon.replan_lead_steps``, the prediction's latency budget), and its first ``lead`` steps'
actions, which are then in the past, are skipped. A chunk executes ``execute_steps`` control
steps (fewer when the skipped ones leave fewer: 8 - lead of an 8-action chunk), and the next
prediction starts ``lead`` steps before they run out, in a worker thread, while the current
chunk executes. With lead 4 on an 8-action chunk it starts the very step the current chunk is
spliced in (the lead is capped at half a chunk so that this always fits, and by default at a
quarter, ``horizon.max_lead_fraction``: skipping more cost short chunks their success on val).
A prediction that is late is waited for at its planned step; it is never spliced earlier or later, so which observation a chunk comes from
and which step uses it never depend on how long the prediction took: a simulated trial is the
same seed for seed on any machine. ``wait_ms`` says, per control step, how long the step waited
for a prediction (a synchronous prediction counts whole: the first chunk of a trial is one).

Where the prediction runs (``horizon.prediction_worker``): by default in its own process
(deploy.prediction_process) at niceness ``horizon.prediction_nice``, for a policy loaded from an
export folder. A thread of the loop's process shares its interpreter lock: each of its ~370
tensor calls per denoising step needs the lock back, so whenever the loop runs Python the
prediction crawls, and while it holds the lock the loop waits, whatever the thread's priority.
A process at a low priority takes only the core time the loop leaves idle. A thread worker
(``thread``, and any policy without a folder: a test double) yields to the control step instead
(``step_started()`` ... ``step_done()``, the runner's step after its sensor reads): a policy whose
``predict`` takes ``pause_point`` calls it before each network call (the encoder, each denoising
step), and there the thread waits while a step runs; a step that must wait for a late chunk lets
it run meanwhile.
"""

from __future__ import annotations

import inspect
import os
import threading
import time
from collections import deque

import numpy as np

from deploy.config import HorizonParams
from deploy.control import ObjectTarget, ObjectToGripper


class ChunkPlanner:
    def __init__(self, policy, o2g: ObjectToGripper, horizon: HorizonParams, rate_hz: float,
                 data_fps: float | None = None, seed: int = 0, async_replan: bool = True) -> None:
        self.policy, self.cfg, self.o2g, self.seed = policy, policy.config, o2g, int(seed)
        self.rate_hz = float(rate_hz)
        # one action = one frame of the demonstrations; a control step covers data_fps / rate_hz
        # of them at the demonstrations' speed, fewer at a lower playback speed (at least one)
        frames_per_step = (data_fps or rate_hz) / rate_hz * horizon.playback_speed
        self.stride = max(1, int(round(frames_per_step)))
        chunk_steps = max(1, self.cfg.n_action_steps // self.stride)  # control steps a chunk covers
        # control steps per chunk, at most what it has left after the skipped ones (_splice)
        self.execute_steps = min(horizon.execute_steps or self.cfg.n_action_steps, self.cfg.n_action_steps)
        # the budget: at most max_lead_fraction of a chunk (at least one step), at most half of it
        # (what is left of a chunk must cover the next one's budget) and no more than a chunk
        # executes; 0: synchronous, predict when the plan runs out
        lead = min(horizon.replan_lead_steps, max(1, int(chunk_steps * horizon.max_lead_fraction)))
        self.lead = min(lead, chunk_steps // 2, self.execute_steps) if async_replan else 0
        self.replan_lead = self.lead
        self.history: deque = deque(maxlen=self.cfg.n_obs_steps)
        self.plan: deque = deque()
        self.policy_ms: list[float] = []  # per prediction, in whichever thread ran it, pauses excluded
        self.wait_ms: list[float] = []  # per control step: how long next_target waited for a chunk
        self.step = 0  # the runner's control step count (the schedule's clock)
        self._speed_from = None  # the previous step's target position (planned_speed)
        self._nice = horizon.prediction_nice
        self._pool, self._pending = None, None
        # the background prediction's own process (deploy.prediction_process), for a policy
        # loaded from an export folder; else (or prediction_worker: thread) a thread
        self._child = None
        if async_replan and self.lead and horizon.prediction_worker == "process":
            from deploy.prediction_process import prediction_process

            self._child = prediction_process(policy, self._nice)
        self._splice_step = 0  # the control step the pending chunk is spliced in at ...
        self._pending_skip = 0  # ... and its actions skipped there (lead; 0 for a prefetched first chunk)
        self._pose_now: np.ndarray | None = None
        self._step_free = threading.Event()  # clear while a control step runs: the worker waits
        self._step_free.set()
        try:  # a policy without pause points (a test double) runs through
            self._pausable = "pause_point" in inspect.signature(policy.predict).parameters
        except (TypeError, ValueError):
            self._pausable = False

    def step_started(self) -> None:
        """A control step starts: a thread worker pauses at its next pause point until
        step_done() (a process worker runs on at its lower priority)."""
        self._step_free.clear()

    def step_done(self) -> None:
        """The control step is done: the worker may run until the next step_started()."""
        self._step_free.set()

    def push(self, step: dict[str, np.ndarray], T_world_object: np.ndarray) -> None:
        """Append one observation step; the first one is repeated to fill the window, like the dataset."""
        self._pose_now = np.asarray(T_world_object)
        while len(self.history) < self.cfg.n_obs_steps - 1:
            self.history.append(step)
        self.history.append(step)

    def clear(self) -> None:
        self.history.clear()

    def new_pick(self) -> None:
        """The next pick of a trial: no window, no plan, and a chunk still predicted for the last
        pick collected and dropped (the worker stays up)."""
        self._step_free.set()
        if self._pending is not None:
            try:
                self._pending.result()
            except Exception:  # noqa: BLE001 - a chunk nobody will execute
                pass
            self._pending = None
        self.history.clear()
        self.plan.clear()
        self._speed_from = None

    def prefetch(self) -> None:
        """Start the first chunk's prediction now, from the current window, for the first
        control step: spliced in there whole (the arm holds still until then, so none of its
        actions have passed). Nothing when re-planning is synchronous or a chunk is planned."""
        if self.lead and self._pending is None and not self.plan:
            self._start_prediction()
            self._splice_step, self._pending_skip = self.step, 0

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """(object poses (k, 4, 4), grip forces (k,)) from the current window, now (blocking)."""
        return self._predict(self._window(), self._pose_now.copy(), self.seed + self.step)

    def next_target(self):
        """The gripper target of this control step: splices the pending chunk in at its planned
        step (waiting for it if it is late), and starts the next prediction on schedule."""
        t0 = time.perf_counter()
        if self._pending is not None and self.step >= self._splice_step:
            chunk, self._pending = self._await(self._pending), None
            self._splice(chunk, self._pending_skip)
        elif not self.plan:
            self._splice(self.predict(), 0)
        self.wait_ms.append((time.perf_counter() - t0) * 1000.0)
        target = self.plan.popleft()
        if self.lead and self._pending is None and len(self.plan) < self.lead:
            self._start_prediction()
        return target

    def planned_speed(self, target) -> float | None:
        """Mean speed (m/s) of the planned TCP path from this step's ``target`` on: the hold
        rule's sign that the motion has come to rest. With no plan ahead (the last step of a
        chunk shorter than the lead leaves) the step into ``target`` from the previous step's;
        None only on a trial's first step without a plan."""
        here = target.T_base_tcp[:3, 3].copy()
        path = [here] + [t.T_base_tcp[:3, 3] for t in self.plan]
        if len(path) < 2 and self._speed_from is not None:
            path = [self._speed_from, here]
        self._speed_from = here
        if len(path) < 2:
            return None
        return float(np.linalg.norm(np.diff(np.array(path), axis=0), axis=1).mean() * self.rate_hz)

    def _await(self, pending):
        """A pending chunk's result; a held step lets the worker run while it waits."""
        if pending.done() or self._step_free.is_set():
            return pending.result()
        self._step_free.set()
        try:
            return pending.result()
        finally:
            self._step_free.clear()

    def close(self) -> None:
        self._step_free.set()  # a paused worker finishes, so shutdown can join it
        if self._child is not None and self._pending is not None:
            from deploy.prediction_process import PredictionProcessError

            try:  # a chunk the trial no longer needs: collected, so the process is free for the next
                self._pending.result()
            except PredictionProcessError:
                pass
            self._pending = None
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool, self._pending = None, None

    def _window(self) -> dict[str, np.ndarray]:
        return {k: np.stack([h[k] for h in self.history]) for k in self.history[-1]}

    def _predict(self, window, T_now, seed, in_worker: bool = False) -> tuple[np.ndarray, np.ndarray]:
        t0, paused = time.perf_counter(), [0.0]

        def pause_point() -> None:
            t = time.perf_counter()
            self._step_free.wait()
            paused[0] += time.perf_counter() - t

        pause = {"pause_point": pause_point} if in_worker and self._pausable else {}
        chunk = self.policy.predict(window, seed=seed, **pause)
        self.policy_ms.append((time.perf_counter() - t0 - paused[0]) * 1000.0)  # paused time excluded
        return self.policy.actions_to_poses(T_now, chunk)

    def _start_prediction(self) -> None:
        """Predict from this step's window in the worker while the plan's last targets execute;
        the chunk is due `lead` control steps from now."""
        args = (self._window(), self._pose_now.copy(), self.seed + self.step)
        if self._child is not None:
            self._child.submit(args[0], args[2])
            self._pending = _ChildChunk(self, args[1])
        else:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor

                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan",
                                                initializer=self._worker_init)
            self._pending = self._pool.submit(self._predict, *args, in_worker=True)
        self._splice_step, self._pending_skip = self.step + self.lead, self.lead

    def _worker_init(self) -> None:
        """The worker's priority (torch's thread count is the process's: the caller sets it)."""
        if self._nice and hasattr(os, "setpriority"):
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self._nice)

    def _splice(self, chunk: tuple[np.ndarray, np.ndarray], skip: int) -> None:
        """The plan becomes `execute_steps` targets of `chunk` (fewer if it runs out), from `skip`
        control steps after the observation it was predicted from (those steps have passed)."""
        poses, forces = chunk
        first = (skip + 1) * self.stride - 1
        idx = list(range(first, min(first + self.execute_steps * self.stride, len(poses)), self.stride))
        idx = idx or [len(poses) - 1]
        targets = [ObjectTarget(np.asarray(poses[i]), float(forces[i])) for i in idx]
        self.plan.clear()
        self.plan.extend(self.o2g.gripper_targets(targets))


class _ChildChunk:
    """A chunk the prediction process is computing, with the Future's done() and result()."""

    def __init__(self, planner: ChunkPlanner, T_now: np.ndarray) -> None:
        self.planner, self.T_now = planner, T_now

    def done(self) -> bool:
        return self.planner._child.done()

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        actions, compute_ms = self.planner._child.result()
        self.planner.policy_ms.append(compute_ms)
        return self.planner.policy.actions_to_poses(self.T_now, actions)
