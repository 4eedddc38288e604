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
"""

from __future__ import annotations

import os
import time
from collections import deque

import numpy as np

from deploy.config import HorizonParams
from deploy.control import ObjectTarget, ObjectToGripper


class ChunkPlanner:
    def __init__(self, policy, o2g: ObjectToGripper, horizon: HorizonParams, rate_hz: float,
                 data_fps: float | None = None, seed: int = 0, async_replan: bool = True) -> None:
        self.policy, self.cfg, self.o2g, self.seed = policy, policy.config, o2g, int(seed)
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
        self.policy_ms: list[float] = []  # per prediction, in whichever thread ran it
        self.wait_ms: list[float] = []  # per control step: how long next_target waited for a chunk
        self.step = 0  # the runner's control step count (the schedule's clock)
        self._nice = horizon.prediction_nice
        self._pool, self._pending = None, None
        self._splice_step = 0  # the control step the pending chunk is spliced in at
        self._pose_now: np.ndarray | None = None

    def push(self, step: dict[str, np.ndarray], T_world_object: np.ndarray) -> None:
        """Append one observation step; the first one is repeated to fill the window, like the dataset."""
        self._pose_now = np.asarray(T_world_object)
        while len(self.history) < self.cfg.n_obs_steps - 1:
            self.history.append(step)
        self.history.append(step)

    def clear(self) -> None:
        self.history.clear()

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """(object poses (k, 4, 4), grip forces (k,)) from the current window, now (blocking)."""
        return self._predict(self._window(), self._pose_now.copy(), self.seed + self.step)

    def next_target(self):
        """The gripper target of this control step: splices the pending chunk in at its planned
        step (waiting for it if it is late), and starts the next prediction on schedule."""
        t0 = time.perf_counter()
        if self._pending is not None and self.step >= self._splice_step:
            chunk, self._pending = self._pending.result(), None
            self._splice(chunk, self.lead)
        elif not self.plan:
            self._splice(self.predict(), 0)
        self.wait_ms.append((time.perf_counter() - t0) * 1000.0)
        target = self.plan.popleft()
        if self.lead and self._pending is None and len(self.plan) < self.lead:
            self._start_prediction()
        return target

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool, self._pending = None, None

    def _window(self) -> dict[str, np.ndarray]:
        return {k: np.stack([h[k] for h in self.history]) for k in self.history[-1]}

    def _predict(self, window, T_now, seed) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        chunk = self.policy.predict(window, seed=seed)
        self.policy_ms.append((time.perf_counter() - t0) * 1000.0)
        return self.policy.actions_to_poses(T_now, chunk)

    def _start_prediction(self) -> None:
        """Predict from this step's window in the worker while the plan's last targets execute;
        the chunk is due `lead` control steps from now."""
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan", initializer=self._worker_init)
        args = (self._window(), self._pose_now.copy(), self.seed + self.step)
        self._pending = self._pool.submit(self._predict, *args)
        self._splice_step = self.step + self.lead

    def _worker_init(self) -> None:
        """The worker's priority (torch's thread count is the process's: the caller sets it)."""
        if self._nice and hasattr(os, "setpriority"):
            import threading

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
