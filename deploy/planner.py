"""Receding-horizon planning for the runner: the observation window, the policy's chunks and the
gripper targets they become.

    planner = ChunkPlanner(policy, o2g, horizon_params, rate_hz, data_fps)
    planner.push(step, T_world_object)      # one observation step (the policy's input keys)
    target = planner.next_target()          # GripperTarget for this control step
    planner.close()

Every ``execute_steps`` control steps the policy predicts a chunk from the last ``n_obs_steps``
observations; its object poses become gripper targets through the grasp offset
(deploy.control.ObjectToGripper). A control step advances ``data_fps / rate_hz *
horizon.playback_speed`` actions of the chunk (at least one). With ``async_replan`` the next
chunk is predicted in a background thread while the plan's last ``replan_lead`` targets
execute; the actions that ran meanwhile are skipped when it arrives.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np

from deploy.config import HorizonParams
from deploy.control import ObjectTarget, ObjectToGripper


class ChunkPlanner:
    def __init__(self, policy, o2g: ObjectToGripper, horizon: HorizonParams, rate_hz: float,
                 data_fps: float | None = None, seed: int = 0, async_replan: bool = True) -> None:
        self.policy, self.cfg, self.o2g, self.seed = policy, policy.config, o2g, int(seed)
        steps = horizon.execute_steps or self.cfg.n_action_steps
        self.execute_steps = min(steps, self.cfg.n_action_steps)
        # one action = one frame of the demonstrations; a control step covers data_fps / rate_hz
        # of them at the demonstrations' speed, fewer at a lower playback speed (at least one)
        frames_per_step = (data_fps or rate_hz) / rate_hz * horizon.playback_speed
        self.stride = max(1, int(round(frames_per_step)))
        # at most what leaves a chunk at least one action after the skipped steps
        fits = max(1, (self.cfg.n_action_steps - 1) // self.stride)
        self.replan_lead = min(horizon.replan_lead_steps, fits)
        self.history: deque = deque(maxlen=self.cfg.n_obs_steps)
        self.plan: deque = deque()
        self.policy_ms: list[float] = []
        self.step = 0  # the runner's control step count (the re-planning's clock)
        self.async_replan, self._pool, self._pending = async_replan, None, None
        self._pending_step = 0  # the control step whose observation the pending chunk is from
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
        """The gripper target of this control step; starts the next prediction when the plan runs low."""
        if not self.plan:
            self._next_plan()
        target = self.plan.popleft()
        if len(self.plan) < self.replan_lead:
            self._start_replan()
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

    def _start_replan(self) -> None:
        """Pipelined re-planning: predict from this step's window while the plan's last
        `replan_lead` targets execute and the next observations come in; the chunk is then
        used that many control steps after it was observed, so those steps' poses are skipped."""
        if self.async_replan and self._pending is None:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor

                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan")
            args = (self._window(), self._pose_now.copy(), self.seed + self.step)
            self._pending = self._pool.submit(self._predict, *args)
            self._pending_step = self.step

    def _next_plan(self) -> None:
        if self._pending is not None:
            (poses, forces), skip = self._pending.result(), self.step - self._pending_step
            self._pending = None
        else:
            (poses, forces), skip = self.predict(), 0
        first = (skip + 1) * self.stride - 1
        idx = list(range(first, min(first + self.execute_steps * self.stride, len(poses)), self.stride))
        idx = idx or [len(poses) - 1]
        targets = [ObjectTarget(np.asarray(poses[i]), float(forces[i])) for i in idx]
        self.plan.extend(self.o2g.gripper_targets(targets))
