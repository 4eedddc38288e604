"""The frozen-policy runner: a fixed-rate closed loop from cameras and tactile pads to a robot.

    policy = load_frozen(path)                                   # deploy.policy_files: the inference side only
    runner = Runner(policy, rig, prompts, robot, gripper, cameras, tactile, deploy_params, clock,
                    spec=task_spec(task))                        # the task's grasp and release rule
    result = runner.run(max_s=30)                                # TrialResult

A trial starts from perception alone (deploy.grasp): the manipulated object's first cloud gives
the perceived object frame and, through the task's GraspSpec, the pre-grasp and grasp poses; the
gripper descends there open, closes under a force limit, and the grasp offset T_object_gripper
is measured from the perceived object pose and the robot's TCP. While held, the object pose is
the TCP pose through that offset. Then one control step (``deploy.rate_hz``), in order:

1. observe: both cameras, the robot and the gripper, and the tactile pads if the policy takes
   touch (stale observation -> stop); online perception (stereo depth, tracked masks, clouds;
   beside them, in a second thread, the pads' force fields). The next chunk is meanwhile
   predicted in a low-priority process (deploy.prediction_process; a thread worker pauses
   from here to the command instead: ChunkPlanner.step_started / step_done);
2. safety: object lost for K frames, measured grip force over the ceiling -> stop;
3. plan: the next gripper target of the receding-horizon plan (deploy.planner);
4. release rule: carry on, hold, or let go (deploy.release, the task's ``release``);
5. move: the target through the SafetyMonitor's step and workspace limits -> ``robot.move_to``;
6. grip: GripForceController tracks the policy's force on the measured normal force.

``TrialResult.step_ms`` times 1-6, the sensor reads excluded; letting go and the retreat after
a release are a phase, like the approach, and are not in the step's time.

Several picks (``tasks.<task>.picks``, Texture Sort): after a release ``next_pick`` starts the
next from perception alone, as the first; the trial completes with the last release.

Touch: a policy whose inputs include tactile gets the pads (a force model is required) for its
input, the grip loop's feedback, the slip reflex and the release rule's support check. Any other
policy gets no touch at all: the runner never reads the pads, and the grip loop runs on the
gripper's own force reading (``GripperState.force_n``), like a plain gripper.

The runner sees only the adapters (deploy.interfaces) and a clock; it never imports sim.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from deploy.clock import Clock, WallClock
from deploy.config import DeployParams
from deploy.control import ObjectToGripper
from deploy.grasp import NO_TURN_RAD, interpolate_pose, plan_grasp, turn_angle
from deploy.grip_force import GripForceController
from deploy.interfaces import HardwareError
from deploy.perception_online import OnlinePerception, OnlineTactile, field_totals
from deploy.planner import ChunkPlanner
from deploy.policy_files import takes_touch
from deploy.release import ReleaseRule
from deploy.safety import SafetyMonitor, SafetyStop, StopReason
from deploy.trace import TrialResult
from pipeline.tasks import TaskSpec

OPEN_M = 0.1
APPROACH_SPEED = 0.25  # m/s, the pre-grasp approach
APPROACH_TURN = 1.0  # rad/s, the pre-grasp approach's turn (a yawed grasp)
RETREAT_M = 0.08  # up after letting go
CONTACT_N = 0.3  # the closing grip touches the object: a pad's normal force above this
SETTLE_S = 0.2  # after the touch, the squeeze settles this long before the first control step


class Runner:
    def __init__(self, policy, rig, prompts, robot, gripper, cameras: dict, tactile: dict,
                 params: DeployParams | None = None, clock: Clock | None = None, force_model=None,
                 perception: OnlinePerception | None = None, seed: int = 0, record_video: bool = True,
                 data_fps: float | None = None, async_replan: bool = True, spec: TaskSpec | None = None,
                 depth_params=None) -> None:
        self.policy, self.cfg = policy, policy.config
        self.p = params or DeployParams()
        self.spec = spec or TaskSpec()
        self.rig, self.robot, self.gripper, self.cameras = rig, robot, gripper, cameras
        self.clock = clock or WallClock()
        self.seed, self.record_video = int(seed), record_video
        from ocra_policy.observation import SCENE_CLOUD

        # depth_params: the online depth (default params.yaml's depth section)
        if perception is not None and depth_params is not None:
            raise ValueError("Runner: pass depth_params to the OnlinePerception you hand in "
                             "(OnlinePerception(rig, prompts, depth_params=...)), not to the Runner as well")
        self.perception = perception or OnlinePerception(rig, prompts, depth_params=depth_params,
                                                         scene_cloud=SCENE_CLOUD in self.cfg.input_keys,
                                                         task_params=self.spec.params, cameras=self.spec.cameras)
        self.reads_depth = bool(getattr(self.perception, "needs_depth", False))
        if self.reads_depth:  # refused before the robot moves, not at the first observation
            for name, cam in cameras.items():
                if not hasattr(cam, "read_depth"):
                    raise HardwareError(f"camera {name}: depth.backend=sensor needs a depth camera, and this "
                                        "adapter has no read_depth (deploy.interfaces.DepthCamera)")
        self.T_world_base = np.asarray(rig.T_world_robot_base if rig.T_world_robot_base is not None else np.eye(4))
        self.o2g = ObjectToGripper(self.T_world_base)
        self.safety = SafetyMonitor(self.p.safety, self.p.force)
        self.grip = GripForceController(self.p.grip_pid, self.p.force, self.p.slip, self.p.dt)
        self.touch = takes_touch(policy)
        if self.touch and (force_model is None or not tactile):
            raise ValueError(f"policy {self.cfg.variant} takes tactile input: pass the tactile pads and the "
                             "tactile force model (tactile_forces.model_dir; run the tactile_force_model stage)")
        # no touch: the pads are never read, whatever adapters were handed in
        self.tactile = tactile if self.touch else {}
        self.online_tactile = OnlineTactile.for_rig(force_model, rig) if self.touch else None
        self.planner = ChunkPlanner(policy, self.o2g, self.p.horizon, self.p.rate_hz, data_fps, self.seed, async_replan)
        self.release_rule = ReleaseRule(self.spec.release, self.p.release, self.touch)
        self.result = TrialResult(grip_feedback="tactile" if self.touch else "gripper_force",
                                  policy_ms=self.planner.policy_ms, prediction_wait_ms=self.planner.wait_ms)
        self._T_world_object0: np.ndarray | None = None
        self._last_target: np.ndarray | None = None
        self._pads_worker = None  # the pads' perception thread (observe), made on first use
        self._release_why: str | None = None  # the release rule let go this step (control_step)
        self._pick_step0 = 0  # the control step this pick's first step was (the release rule's clock)

    # ------------------------------------------------------------------ observe

    def observe(self, hold_prediction: bool = False) -> dict[str, Any]:
        """Read every sensor, then perceive; ``hold_prediction``: a control step starts after the
        reads (the planner's thread worker pauses until run() says the step is done)."""
        now = self.clock.now()
        t_read, c_read = time.perf_counter(), time.process_time()
        obs: dict[str, Any] = {"rgb": {}, "tactile": {}}
        for name, cam in self.cameras.items():
            stamp, img = cam.read()
            self.safety.check_observation(stamp, now, f"camera {name}")
            obs["rgb"][name] = img
        if self.reads_depth:
            obs["depth"] = {}
            for name, cam in self.cameras.items():
                stamp, depth = cam.read_depth()
                self.safety.check_observation(stamp, now, f"depth camera {name}")
                obs["depth"][name] = depth
        for pad, sensor in self.tactile.items():
            stamp, img = sensor.read()
            self.safety.check_observation(stamp, now, f"tactile pad {pad}")
            obs["tactile"][pad] = img
        obs["robot"] = self.robot.get_state()
        self.safety.check_observation(obs["robot"].stamp_s, now, "robot state")
        obs["gripper"] = self.gripper.get_state()
        if hold_prediction:
            self.planner.step_started()
        t_perc = time.perf_counter()
        obs["sense_ms"] = (t_perc - t_read) * 1000.0
        obs["sense_cpu_ms"] = (time.process_time() - c_read) * 1000.0
        depth = {"depths": obs["depth"]} if "depth" in obs else {}
        # the pads' DIS and force U-Net beside the cameras' stereo, masks and clouds: neither
        # reads the other, and most of each leaves a core idle (numpy, one torch thread)
        fields = self._tactile_pool().submit(self.online_tactile.step_pads, obs["tactile"]) \
            if self.online_tactile is not None else None
        obs["frame"] = self.perception.step(obs["rgb"], seed=self.seed, **depth)
        if fields is not None:
            obs["fields"] = fields.result()
        obs["perceive_ms"] = (time.perf_counter() - t_perc) * 1000.0
        obs["perceive_parts_ms"] = {**self.perception.times.take(),
                                    **(self.online_tactile.times.take() if self.online_tactile else {})}
        if self.record_video:
            self.result.frames.append(np.concatenate([obs["rgb"][c] for c in self.cameras], axis=1))
        return obs

    def _tactile_pool(self):
        if self._pads_worker is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pads_worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pads")
        return self._pads_worker

    def pad_forces(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """(normal per pad, |shear| per pad): tactile totals with touch, else the gripper's own
        force reading on both fingers and no shear."""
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
        from ocra_policy.observation import POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key
        from pipeline.actions import pose_to_state

        fr = obs["frame"]
        step = {POINT_CLOUD: fr.point_cloud,
                STATE: pose_to_state(self.object_pose(obs)[None])[0].astype(np.float32)}
        if fr.scene_cloud is not None:
            step[SCENE_CLOUD] = fr.scene_cloud
        for c in self.cfg.cameras:
            if c in obs["rgb"]:
                step[image_key(c)] = obs["rgb"][c]
        if self.touch:
            step[TACTILE] = np.stack([obs["fields"][p] for p in self.tactile]).astype(np.float32)
        return {k: v for k, v in step.items() if k in self.cfg.input_keys}

    def push(self, obs) -> None:
        self.planner.push(self.observation_step(obs), self.object_pose(obs))

    # ------------------------------------------------------------------ phases

    def to_base(self, T_world) -> np.ndarray:
        return np.linalg.inv(self.T_world_base) @ T_world

    def approach_and_grasp(self, max_wait_s: float = 1.5) -> None:
        """Perceive the object, go to the task's pre-grasp and grasp, close on the policy's force."""
        fr = self.observe()["frame"]
        if not fr.visible:
            raise SafetyStop(StopReason.OBJECT_LOST, "the manipulated object is not seen at the start")
        plan = plan_grasp(fr.manipulated, self.spec.grasp)
        self._T_world_object0 = plan.T_world_object
        self.gripper.set_position(OPEN_M)
        for T in (plan.T_world_pregrasp, plan.T_world_grasp):
            self.stream_to(self.to_base(T))
        self.note(f"pre-grasp at {np.round(plan.T_world_grasp[:3, 3], 3).tolist()} from perception")
        self.push(self.observe())
        _, forces = self.planner.predict()
        f0 = float(np.clip(max(float(np.max(forces)), self.spec.grasp.close_min_n), self.p.force.min_n,
                           self.p.force.max_n))
        # the first chunk may be predicted from the settle's observation `lead_s` before it ends
        lead_s = min(self.p.horizon.first_chunk_lead_steps * self.p.dt, SETTLE_S)
        obs = self.close_on_object(f0, max_wait_s, SETTLE_S - lead_s)
        self.o2g.record_grasp(self._T_world_object0, obs["robot"].T_base_tcp)
        self.grip.reset()
        self.release_rule.start(f0)
        self.planner.clear()
        self.push(obs)
        if lead_s > 0:
            self.planner.prefetch()
            self.clock.wait(lead_s)
        self.note(f"grasp closed at {f0:.1f} N")

    def close_on_object(self, force_n: float, max_wait_s: float, settle_s: float = SETTLE_S) -> dict[str, Any]:
        """Close under ``force_n`` until the fingers touch (the gripper's flag or the pads), settle."""
        self.gripper.set_force(force_n)
        t_end = self.clock.now() + max_wait_s
        while self.clock.now() < t_end:
            self.clock.wait(self.p.dt)
            obs = self.observe()
            normal, _ = self.pad_forces(obs)
            if obs["gripper"].object_detected or float(np.min(normal)) > CONTACT_N:
                break
        self.clock.wait(settle_s)  # let the squeeze settle
        return self.observe()

    def stream_to(self, T_base_goal: np.ndarray, speed: float = APPROACH_SPEED) -> None:
        """Straight-line TCP motion (and turn) streamed at the control rate, observing every tick."""
        start = self.robot.get_state().T_base_tcp
        dist = float(np.linalg.norm(T_base_goal[:3, 3] - start[:3, 3]))
        turn = turn_angle(start[:3, :3], T_base_goal[:3, :3])
        n = max(1, int(np.ceil(dist / (speed * self.p.dt))), int(np.ceil(turn / (APPROACH_TURN * self.p.dt))) if turn >= NO_TURN_RAD else 1)
        for i in range(1, n + 1):
            T = interpolate_pose(start, T_base_goal, i / n)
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
        """One step after the grasp, the method's steps in order; True when the trial completed."""
        normal, shear = self.check_safety(obs)
        target = self.planner.next_target()
        lifted = float(self.object_pose(obs)[2, 3] - self._T_world_object0[2, 3])
        decision = self.release_rule.step(float(target.grip_force_n), lifted, shear,
                                          self.result.steps - self._pick_step0, self.planner.planned_speed(target))
        command = float("nan")
        if decision.action == "carry":
            self.move(target.T_base_tcp, obs)
        if decision.action not in ("release", "complete"):
            command = self.grip_to(decision.grip_n, normal, decision.slip_shear)
        self.record_step(obs, target, command, normal)
        if decision.action == "release":
            self._release_why = decision.why  # run() lets go once the step is timed
            return True
        if decision.action == "complete":
            self.note(f"completed at step {self.result.steps} ({decision.why})")
            return True
        return False

    def record_step(self, obs, target, command_n: float, normal: np.ndarray) -> None:
        """This step in the trial's trace: the perceived object, the chunk still to execute (as
        TCP targets in the world frame), the policy's grip force, the command and the pads' force."""
        chunk = [target.T_base_tcp] + [t.T_base_tcp for t in self.planner.plan]
        self.result.trace.record(self.result.steps, self.clock.now(), self.object_pose(obs),
                                 [self.T_world_base @ T for T in chunk], float(target.grip_force_n), command_n,
                                 normal)

    def note(self, text: str) -> None:
        self.result.events.append(text)
        self.result.trace.event(self.result.steps, text)

    def check_safety(self, obs) -> tuple[np.ndarray, np.ndarray]:
        """Object still seen, measured grip force under the ceiling; returns (normal, shear) per pad."""
        self.safety.update_object_visibility(obs["frame"].visible)
        normal, shear = self.pad_forces(obs)
        self.safety.check_measured_force(normal)
        return normal, shear

    def move(self, T_base_tcp: np.ndarray, obs) -> None:
        start = self._last_target if self._last_target is not None else obs["robot"].T_base_tcp
        pivot = np.linalg.inv(self.o2g.T_object_gripper)[:3, 3] if self.o2g.grasped else None  # the object's origin
        if pivot is not None and self.p.safety.held_floor_margin_m is not None:
            floor = self.to_base(self._T_world_object0)[2, 3] - self.p.safety.held_floor_margin_m
            T_base_tcp = self.safety.keep_above(T_base_tcp, pivot, floor)
        safe = self.safety.limit_target(start, T_base_tcp, pivot_tcp=pivot)
        self.robot.move_to(safe)
        self._last_target = safe

    def grip_to(self, setpoint_n: float, normal: np.ndarray, shear: np.ndarray) -> float:
        cmd = self.grip.step(setpoint_n, normal, shear)
        force_n = self.safety.limit_grip_command(max(cmd.force_n, 0.0))
        self.gripper.set_force(force_n)
        return float(force_n)

    def release(self, obs, why: str = "") -> None:
        self.gripper.set_position(OPEN_M)
        self.result.picks_released += 1
        self.result.released = self.result.picks_released >= self.spec.picks  # every pick let go
        self.note(f"released at step {self.result.steps}" + (f" ({why})" if why else ""))
        T = obs["robot"].T_base_tcp.copy()
        for _ in range(int(round(0.6 / self.p.dt))):
            self.clock.wait(self.p.dt)
            self.observe()
        T[2, 3] += RETREAT_M
        self.stream_to(T)

    def next_pick(self) -> None:
        """Forget the last pick's object, grasp and window: the next pick starts from perception."""
        self.perception.reset_tracks()
        if self.online_tactile is not None:
            self.online_tactile.reset()
        self.planner.new_pick()
        self.o2g.forget_grasp()
        self.safety.lost_frames = 0
        self._T_world_object0, self._release_why, self._pick_step0 = None, None, self.result.steps
        self.note(f"pick {self.result.picks_released + 1} of {self.spec.picks}")

    def run(self, max_s: float = 30.0) -> TrialResult:
        r = self.result
        t_end = self.clock.now() + max_s
        try:
            for pick in range(self.spec.picks):
                if pick:
                    self.next_pick()
                self.approach_and_grasp()
                if not self.control_loop(t_end):
                    break
            else:
                r.completed = True
        except SafetyStop as stop:
            self.stop(stop)
        finally:
            self.planner.close()
            if self._pads_worker is not None:
                self._pads_worker.shutdown(wait=True)
                self._pads_worker = None
        r.events += [f"{e.reason.value}: {e.detail}" for e in self.safety.events]
        return r

    def control_loop(self, t_end: float) -> bool:
        """One pick's control steps, from the grasp to the release rule's end; False when the
        trial's time ran out first."""
        r = self.result
        while self.clock.now() < t_end:
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                obs = self.observe(hold_prediction=True)
                self.push(obs)
                limited = len(self.safety.events)
                done = self.control_step(obs)
            finally:
                self.planner.step_done()
            step_ms = (time.perf_counter() - t0) * 1000.0 - obs["sense_ms"]
            step_cpu_ms = (time.process_time() - c0) * 1000.0 - obs["sense_cpu_ms"]
            if self._release_why is not None:  # letting go and the retreat: a phase, like the approach
                self.release(obs, self._release_why)
            for e in self.safety.events[limited:]:  # commands the monitor limited this step
                r.trace.event(r.steps, f"{e.reason.value}: {e.detail}")
            r.add_step(step_ms, step_cpu_ms, obs["sense_ms"], obs["perceive_ms"], obs["perceive_parts_ms"])
            self.planner.step = r.steps
            if done:
                return True
            self.clock.wait(self.p.dt)
        return False

    def stop(self, stop: SafetyStop) -> None:
        self.result.stop_reason, self.result.stop_detail = stop.reason.value, str(stop)
        self.result.trace.event(self.result.steps, f"stop: {stop.reason.value}: {stop}")
        self.robot.stop()
        if stop.reason.opens_gripper:
            self.gripper.set_position(OPEN_M)
        for _ in range(5):  # let the world show what the stop left behind
            self.clock.wait(self.p.dt)

