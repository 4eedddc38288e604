"""The frozen-policy runner: a fixed-rate closed loop from cameras and tactile pads to a robot.

    policy = load_frozen(path)                                   # ocra_train.load_policy only
    runner = Runner(policy, rig, prompts, robot, gripper, cameras, tactile, deploy_params, clock)
    result = runner.run(max_s=30)                                # TrialResult

One control step (``deploy.rate_hz``): read both cameras, both tactile pads, the robot and the
gripper (stale observation -> stop) -> online perception (stereo depth, classical masks with
tracking, clouds; tactile force fields when a force model is given) -> object lost for K
frames -> stop -> every ``execute_steps`` steps ``policy.predict`` on the last n_obs_steps
observations -> target object poses -> gripper targets through the grasp offset
(ObjectToGripper) -> SafetyMonitor step/workspace limits -> ``robot.move_to``; the grip force
follows the predicted force through GripForceController on the pads' measured normal force
(tactile totals; without a force model the gripper's own force reading, ``grip_feedback``).

A trial starts from perception alone: the manipulated object's cloud gives the pre-grasp pose
(circle fit of its visible side + its top), the gripper descends there open, closes under a
force limit, and the grasp offset T_object_gripper is measured from the perceived object pose
and the robot's TCP. While held, the object pose is the TCP pose through that offset (the
object frame is the first cloud's centroid with world axes, as in the trajectories stage).
The trial completes when the policy's force stays below ``release.below_n`` for
``release.confirm_steps`` steps after the object was carried, or drops below it while the pads
show a support (``release.supported``): the gripper opens and retreats. A control step advances
``data_fps / rate_hz * horizon.playback_speed`` actions of the plan.

The runner sees only the adapters (deploy.interfaces) and a clock; it never imports sim.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from deploy.config import DeployParams
from deploy.control import ObjectToGripper
from deploy.grip_force import GripForceController
from deploy.perception_online import OnlinePerception, OnlineTactile, field_totals, grasp_centre
from deploy.safety import SafetyMonitor, SafetyStop

GRASP_FLOOR_N = 5.0  # the grasp closes with at least this (the first chunk may predict ~0)
PREGRASP_ABOVE_M = 0.10
GRASP_BELOW_TOP_M = 0.035
OPEN_M = 0.1
APPROACH_SPEED = 0.25  # m/s, the pre-grasp approach


class Clock(Protocol):
    def now(self) -> float: ...

    def wait(self, dt: float) -> None: ...


class WallClock:
    """Hardware: monotonic time, sleeping to the next tick."""

    def __init__(self) -> None:
        self._next = None

    def now(self) -> float:
        return time.monotonic()

    def wait(self, dt: float) -> None:
        t = time.monotonic()
        self._next = (self._next or t) + dt
        if self._next > t:
            time.sleep(self._next - t)
        else:
            self._next = t


@dataclass
class TrialResult:
    completed: bool = False
    stop_reason: str | None = None
    stop_detail: str = ""
    steps: int = 0
    step_ms: list[float] = field(default_factory=list)  # observe -> command, sensor reads excluded
    step_cpu_ms: list[float] = field(default_factory=list)  # the same in this process's CPU time
    sense_ms: list[float] = field(default_factory=list)  # the adapters' reads (rendering in sim)
    perceive_ms: list[float] = field(default_factory=list)
    policy_ms: list[float] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)  # (H, C*W, 3) per step, for the video
    events: list[str] = field(default_factory=list)
    grip_feedback: str = "tactile"


def load_frozen(path) -> Any:
    """The frozen export (config.json + safetensors) through ocra_train's loader, nothing else."""
    from ocra_train.modeling import load_policy

    return load_policy(path)


class Runner:
    def __init__(self, policy, rig, prompts, robot, gripper, cameras: dict, tactile: dict,
                 params: DeployParams | None = None, clock: Clock | None = None, force_model=None,
                 perception: OnlinePerception | None = None, seed: int = 0, record_video: bool = True,
                 data_fps: float | None = None, async_replan: bool = True) -> None:
        self.policy, self.cfg = policy, policy.config
        self.p = params or DeployParams()
        self.rig, self.robot, self.gripper = rig, robot, gripper
        self.cameras, self.tactile = cameras, tactile
        self.clock = clock or WallClock()
        self.seed, self.record_video = int(seed), record_video
        self.perception = perception or OnlinePerception(rig, prompts)
        self.T_world_base = np.asarray(rig.T_world_robot_base if rig.T_world_robot_base is not None else np.eye(4))
        self.o2g = ObjectToGripper(self.T_world_base)
        self.safety = SafetyMonitor(self.p.safety, self.p.force)
        self.grip = GripForceController(self.p.grip_pid, self.p.force, self.p.slip, self.p.dt)
        from ocra_train.observation import TACTILE

        self.needs_tactile = TACTILE in self.cfg.input_keys
        if self.needs_tactile and force_model is None:
            raise ValueError(f"policy {self.cfg.variant} takes tactile input: pass the tactile force model "
                             "(tactile_forces.model_dir; run the tactile_force_model stage)")
        self.online_tactile = None
        if force_model is not None and tactile:
            pad0 = next(iter(rig.tactile_pads.values()))
            cell_px = max(1, int(round(float(force_model.cell_mm) / pad0.mm_per_px)))
            self.online_tactile = OnlineTactile(force_model, cell_px)
        steps = self.p.horizon.execute_steps or self.cfg.n_action_steps
        self.execute_steps = min(steps, self.cfg.n_action_steps)
        # one action = one frame of the demonstrations; a control step covers data_fps / rate_hz
        # of them at the demonstrations' speed, fewer at a lower playback speed (at least one)
        frames_per_step = (data_fps or self.p.rate_hz) / self.p.rate_hz * self.p.horizon.playback_speed
        self.stride = max(1, int(round(frames_per_step)))
        # at most what leaves a chunk at least one action after the skipped steps
        fits = max(1, (self.cfg.n_action_steps - 1) // self.stride)
        self.replan_lead = min(self.p.horizon.replan_lead_steps, fits)
        self.history: deque = deque(maxlen=self.cfg.n_obs_steps)
        self.plan: deque = deque()
        self.async_replan, self._pool, self._pending = async_replan, None, None
        self._pending_step = 0  # the control step whose observation the pending chunk is from
        self.result = TrialResult(grip_feedback="tactile" if self.online_tactile else "gripper_force")
        self._T_world_object0: np.ndarray | None = None
        self._carried_shear: float | None = None  # running mean of the total pad shear while carried
        self._last_target: np.ndarray | None = None

    # ------------------------------------------------------------------ observe + perceive

    def observe(self) -> dict[str, Any]:
        now = self.clock.now()
        t_read, c_read = time.perf_counter(), time.process_time()
        obs: dict[str, Any] = {"rgb": {}, "tactile": {}}
        for name, cam in self.cameras.items():
            stamp, img = cam.read()
            self.safety.check_observation(stamp, now, f"camera {name}")
            obs["rgb"][name] = img
        for pad, sensor in self.tactile.items():
            stamp, img = sensor.read()
            self.safety.check_observation(stamp, now, f"tactile pad {pad}")
            obs["tactile"][pad] = img
        obs["robot"] = self.robot.get_state()
        self.safety.check_observation(obs["robot"].stamp_s, now, "robot state")
        obs["gripper"] = self.gripper.get_state()
        t_perc = time.perf_counter()
        obs["sense_ms"] = (t_perc - t_read) * 1000.0
        obs["sense_cpu_ms"] = (time.process_time() - c_read) * 1000.0
        frame = self.perception.step(obs["rgb"], seed=self.seed)
        obs["frame"] = frame
        if self.online_tactile is not None:
            obs["fields"] = {pad: self.online_tactile.step(pad, img) for pad, img in obs["tactile"].items()}
        obs["perceive_ms"] = (time.perf_counter() - t_perc) * 1000.0
        if self.record_video:
            self.result.frames.append(np.concatenate([obs["rgb"][c] for c in self.cameras], axis=1))
        return obs

    def pad_forces(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(normal per pad, |shear| per pad): tactile totals, else the gripper's force reading."""
        if "fields" in obs:
            tot = np.array([field_totals(f) for f in obs["fields"].values()])
            return tot[:, 0], tot[:, 1]
        f = float(obs["gripper"].force_n)
        return np.array([f, f]), np.zeros(2)

    def object_pose(self, obs) -> np.ndarray:
        if self.o2g.grasped:
            return self.o2g.object_pose_from_tcp(obs["robot"].T_base_tcp)
        return self._T_world_object0

    def observation_step(self, obs) -> dict[str, np.ndarray]:
        from ocra_train.observation import POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key
        from pipeline.actions import pose_to_state

        fr = obs["frame"]
        step = {POINT_CLOUD: fr.point_cloud, SCENE_CLOUD: fr.scene_cloud,
                STATE: pose_to_state(self.object_pose(obs)[None])[0].astype(np.float32)}
        for c in self.cfg.cameras:
            if c in obs["rgb"]:
                step[image_key(c)] = obs["rgb"][c]
        if self.needs_tactile:
            step[TACTILE] = np.stack([obs["fields"][p] for p in self.tactile]).astype(np.float32)
        return {k: v for k, v in step.items() if k in self.cfg.input_keys}

    def push(self, obs) -> None:
        step = self.observation_step(obs)
        self._pose_now = self.object_pose(obs)
        while len(self.history) < self.cfg.n_obs_steps - 1:  # pad at the start like the dataset
            self.history.append(step)
        self.history.append(step)

    def predict(self) -> tuple[np.ndarray, np.ndarray]:
        """Predict from the current window now (blocking)."""
        return self._predict(self._window(), self._pose_now.copy(), self.seed + self.result.steps)

    def _window(self) -> dict[str, np.ndarray]:
        return {k: np.stack([h[k] for h in self.history]) for k in self.history[-1]}

    def _predict(self, window, T_now, seed) -> tuple[np.ndarray, np.ndarray]:
        t0 = time.perf_counter()
        chunk = self.policy.predict(window, seed=seed)
        self.result.policy_ms.append((time.perf_counter() - t0) * 1000.0)
        return self.policy.actions_to_poses(T_now, chunk)

    def _start_replan(self) -> None:
        """Pipelined re-planning: predict from this step's window while the plan's last
        `replan_lead` targets execute and the next observations come in; the chunk is then
        used that many control steps after it was observed, so those steps' poses are skipped."""
        if self.async_replan and self._pending is None:
            if self._pool is None:
                from concurrent.futures import ThreadPoolExecutor

                self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="replan")
            args = (self._window(), self._pose_now.copy(), self.seed + self.result.steps)
            self._pending = self._pool.submit(self._predict, *args)
            self._pending_step = self.result.steps

    def _next_plan(self) -> None:
        if self._pending is not None:
            (poses, forces), skip = self._pending.result(), self.result.steps - self._pending_step
            self._pending = None
        else:
            (poses, forces), skip = self.predict(), 0
        first = (skip + 1) * self.stride - 1
        idx = list(range(first, min(first + self.execute_steps * self.stride, len(poses)), self.stride))
        idx = idx or [len(poses) - 1]
        self.plan.extend(self.o2g.gripper_targets([_target(poses[i], forces[i]) for i in idx]))

    # ------------------------------------------------------------------ phases

    def to_base(self, T_world) -> np.ndarray:
        return np.linalg.inv(self.T_world_base) @ T_world

    def approach_and_grasp(self, max_wait_s: float = 1.5) -> None:
        obs = self.observe()
        fr = obs["frame"]
        if not fr.visible:
            raise SafetyStop(_reason("OBJECT_LOST"), "the manipulated object is not seen at the start")
        T0 = np.eye(4)
        T0[:3, 3] = fr.manipulated.mean(axis=0)  # the trajectories stage's object frame
        self._T_world_object0 = T0
        centre, top = grasp_centre(fr.manipulated)
        T_grasp = np.eye(4)
        T_grasp[:3, 3] = [centre[0], centre[1], max(top - GRASP_BELOW_TOP_M, 0.03)]
        T_above = T_grasp.copy()
        T_above[2, 3] += PREGRASP_ABOVE_M
        self.gripper.set_position(OPEN_M)
        for T in (T_above, T_grasp):
            self.stream_to(self.to_base(T))
        self.result.events.append(f"pre-grasp at {np.round(T_grasp[:3, 3], 3).tolist()} from perception")
        obs = self.observe()
        self.push(obs)
        _, forces = self.predict()
        f0 = float(np.clip(max(float(np.max(forces)), GRASP_FLOOR_N), self.p.force.min_n, self.p.force.max_n))
        self.gripper.set_force(f0)
        t_end = self.clock.now() + max_wait_s
        while self.clock.now() < t_end:
            self.clock.wait(self.p.dt)
            obs = self.observe()
            normal, _ = self.pad_forces(obs)
            if obs["gripper"].object_detected or float(np.min(normal)) > 0.3:
                break
        self.clock.wait(0.2)  # let the squeeze settle
        obs = self.observe()
        self.o2g.record_grasp(self._T_world_object0, obs["robot"].T_base_tcp)
        self.grip.reset()
        self._grip_set = f0
        self._low_force_steps = 0
        self.history.clear()
        self.push(obs)
        self.result.events.append(f"grasp closed at {f0:.1f} N")

    def stream_to(self, T_base_goal: np.ndarray, speed: float = APPROACH_SPEED) -> None:
        """Straight-line TCP motion streamed at the control rate, observing every tick."""
        start = self.robot.get_state().T_base_tcp
        dist = float(np.linalg.norm(T_base_goal[:3, 3] - start[:3, 3]))
        n = max(1, int(np.ceil(dist / (speed * self.p.dt))))
        for i in range(1, n + 1):
            T = T_base_goal.copy()
            T[:3, 3] = start[:3, 3] + (T_base_goal[:3, 3] - start[:3, 3]) * i / n
            prev = self._last_target if self._last_target is not None else start
            T = self.safety.limit_target(prev, T)  # workspace box and step limits apply here too
            self.robot.move_to(T)
            self._last_target = T
            self.clock.wait(self.p.dt)
            self.observe()
        for _ in range(3):  # settle on the goal
            self.clock.wait(self.p.dt)
            self.observe()

    def control_step(self, obs) -> bool:
        """One step after the grasp; True when the trial completed (released)."""
        self.safety.update_object_visibility(obs["frame"].visible)
        normal, shear = self.pad_forces(obs)
        self.safety.check_measured_force(normal)
        if not self.plan:
            self._next_plan()
        target = self.plan.popleft()
        if len(self.plan) < self.replan_lead:
            self._start_replan()
        lifted = self.object_pose(obs)[2, 3] - self._T_world_object0[2, 3]
        self._max_lift = max(getattr(self, "_max_lift", 0.0), float(lifted))
        carried = self.result.steps > 3 and self._max_lift > 0.02
        supported = self._track_support(carried, lifted, shear)
        grip_target = float(target.grip_force_n)
        pending = carried and grip_target < self.p.release.below_n
        if pending:
            self._low_force_steps += 1
            if self._low_force_steps >= self.p.release.confirm_steps or supported:
                self.release(obs, "set down: the pads show a support" if supported else "")
                return True
            # about to let go: hold the grip and the pose until the policy confirms the
            # release (moving on would push the object into the surface it is set down on)
            grip_target = self._grip_set
        else:
            self._low_force_steps = 0
            if grip_target >= self.p.release.below_n:
                self._grip_set = grip_target
            start = self._last_target if self._last_target is not None else obs["robot"].T_base_tcp
            safe = self.safety.limit_target(start, target.T_base_tcp)
            self.robot.move_to(safe)
            self._last_target = safe
        # shear from a support pushing back is not the object slipping out of the grip
        cmd = self.grip.step(grip_target, normal, np.zeros_like(shear) if supported else shear)
        self.gripper.set_force(self.safety.limit_grip_command(max(cmd.force_n, 0.0)))
        return False

    def _track_support(self, carried: bool, lifted: float, shear) -> bool:
        """Whether the object rests on something (deploy.release.supported); while it is carried
        clear of anything, the running mean of the total pad shear is its weight's share."""
        if self.online_tactile is None or not carried:
            return False
        total = float(np.sum(shear))
        supported = self.p.release.supported(total, self._carried_shear)
        if not supported and lifted > 0.02:
            self._carried_shear = total if self._carried_shear is None else 0.8 * self._carried_shear + 0.2 * total
        return supported

    def release(self, obs, why: str = "") -> None:
        self.gripper.set_position(OPEN_M)
        self.result.events.append(f"released at step {self.result.steps}" + (f" ({why})" if why else ""))
        T = obs["robot"].T_base_tcp.copy()
        for _ in range(int(round(0.6 / self.p.dt))):
            self.clock.wait(self.p.dt)
            self.observe()
        T[2, 3] += 0.08
        self.stream_to(T)

    def run(self, max_s: float = 30.0) -> TrialResult:
        r = self.result
        t_end = self.clock.now() + max_s
        try:
            self.approach_and_grasp()
            while self.clock.now() < t_end:
                t0, c0 = time.perf_counter(), time.process_time()
                obs = self.observe()
                self.push(obs)
                done = self.control_step(obs)
                r.step_ms.append((time.perf_counter() - t0) * 1000.0 - obs["sense_ms"])
                r.step_cpu_ms.append((time.process_time() - c0) * 1000.0 - obs["sense_cpu_ms"])
                r.sense_ms.append(obs["sense_ms"])
                r.perceive_ms.append(obs["perceive_ms"])
                r.steps += 1
                if done:
                    r.completed = True
                    break
                self.clock.wait(self.p.dt)
        except SafetyStop as stop:
            r.stop_reason, r.stop_detail = stop.reason.value, str(stop)
            self.robot.stop()
            if stop.reason.opens_gripper:
                self.gripper.set_position(OPEN_M)
            for _ in range(5):  # let the world show what the stop left behind
                self.clock.wait(self.p.dt)
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
                self._pool, self._pending = None, None
        r.events += [f"{e.reason.value}: {e.detail}" for e in self.safety.events]
        return r


def _reason(name: str):
    from deploy.safety import StopReason

    return getattr(StopReason, name)


def _target(T_world_object, force):
    from deploy.control import ObjectTarget

    return ObjectTarget(np.asarray(T_world_object), float(force))
