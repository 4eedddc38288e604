"""The simulated robot for closed-loop evaluation: a floating parallel gripper in the task scene.

``RobotWorld(task, seed, cfg)`` builds the task's world (sim/tasks/) with ``gripper="robot"``: a
dark-metal two-finger gripper (same pad geometry, friction and pad frames as the demonstrator's
tool, no hand or arm) welded to a mocap target, seen by the rig cameras of ``cfg.cameras`` (one
of them optionally replaced by an ``evaluate.camera_override``). Its fingers are position servos
whose force limit is set per command, so ``command_fingers(0, F)`` closes each finger onto the
object with F.

The runner reaches it only through the 'sim' adapters in deploy/hardware/sim.py (SimRobot,
SimGripper, SimCamera, SimTactile), which wrap this world like the FAIRINO adapter wraps its
vendor SDK and hand out sensor data only: the TCP pose, the finger opening and force, camera
frames, tactile images.

Time advances only through ``world.advance(dt)`` (the evaluate stage's clock). Truth (object
poses) is read only by ``truth_success`` (the world's judge, sim/judge.py) and the world's own
trial log, never by an adapter.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from sim.demos import SETTLE_S, _pose  # sets MUJOCO_GL
import mujoco  # noqa: E402  (after sim.demos chose the GL backend)
from pipeline.formats import Rig, TactilePad  # noqa: E402
from sim.config import CameraPose, SimConfig  # noqa: E402
from sim.contacts import PadForceReader  # noqa: E402
from sim.grippers import FINGER_TRAVEL  # noqa: E402
from sim.render import RigRenderer, rig_cameras  # noqa: E402
from sim.robot_gripper import ROBOT_FORCE_LIMIT, ROBOT_START  # noqa: E402
from sim.judge import Trial, TrialLog  # noqa: E402
from sim.scenes import build_scene  # noqa: E402
from sim.sensor_depth import degrade_depth  # noqa: E402
from sim.tasks import world_for  # noqa: E402
from sim.trial_recorder import TrialRecorder  # noqa: E402


def override_cameras(cfg: SimConfig, override: Any | None) -> SimConfig:
    """cfg with one camera replaced by ``override`` ({camera, pos, lookat, fovy_deg} or an
    object with those attributes), for view generalisation at test time."""
    if override is None:
        return cfg
    get = override.get if isinstance(override, dict) else (lambda k, d=None: getattr(override, k, d))
    name = get("camera")
    if name not in cfg.cameras:
        raise ValueError(f"camera_override.camera: {name!r} is not a rig camera ({', '.join(cfg.cameras)})")
    cams = dict(cfg.cameras)
    cams[name] = CameraPose(tuple(get("pos")), tuple(get("lookat")), float(get("fovy_deg", 50.0)))
    return replace(cfg, rig=None, cameras=cams)


# ----------------------------------------------------------------------------- the world


class RobotWorld:
    """One trial's MuJoCo world: the task scene with the robot gripper, the rig, the tactile pads."""

    def __init__(self, task: str, seed: int, cfg: SimConfig | None = None, camera_override: Any = None,
                 variant: str | None = None, tactile_params: Any = None, world: str | None = None) -> None:
        from sim.tactile.config import TactileSensorParams
        from sim.tactile.sensor import TactileSensor

        self.cfg = override_cameras(cfg or SimConfig(), camera_override)
        ss = np.random.SeedSequence(int(seed))
        scene_ss, tac_ss = ss.spawn(2)
        srng = np.random.default_rng(scene_ss)
        self.world = world_for(task, world=world)
        if variant is None:
            variant = self.world.trial_variant(int(seed))
        self.scene = build_scene(task, srng, self.cfg, "robot", variant, world=self.world.name)
        self.model = mujoco.MjModel.from_xml_string(self.scene.xml)
        self.model.opt.timestep = self.cfg.timestep
        self.data = mujoco.MjData(self.model)
        sp = self.scene.gripper
        self.spec = sp
        self._hand = self.model.body(sp.root_body).id
        self._mocap = int(np.ravel(self.model.body(sp.mocap_body).mocapid)[0])
        self._act = [self.model.actuator(a).id for a in sp.actuators]
        self._jadr = [self.model.jnt_qposadr[self.model.joint(j).id] for j in sp.finger_joints]
        self._obj_bodies = [self.model.body(o.body).id for o in self.scene.objects]
        geom_obj = {g: k for k, b in enumerate(self._obj_bodies)
                    for g in range(self.model.ngeom) if self.model.geom_bodyid[g] == b}
        self.pads = PadForceReader(self.model, sp.pad_geoms, sp.pad_sites, geom_obj)
        self.T_world_base = np.eye(4)
        start = np.eye(4)
        start[:3, 3] = ROBOT_START
        self._target = start.copy()
        self._from = start.copy()
        self.set_mocap(start)
        self.data.qpos[self._jadr[0]] = self.data.qpos[self._jadr[1]] = FINGER_TRAVEL
        self.data.ctrl[self._act] = FINGER_TRAVEL
        mujoco.mj_forward(self.model, self.data)
        for _ in range(int(round(SETTLE_S / self.cfg.timestep))):
            mujoco.mj_step(self.model, self.data)
        self.t0 = float(self.data.time)
        self.renderer = RigRenderer(self.model, self.cfg.camera_names, self.cfg.width, self.cfg.height,
                                    self.scene.body_labels(), fast=self.cfg.fast_render)
        self._frame_cache: tuple[float, np.ndarray, np.ndarray | None] | None = None
        self._depth_cache: tuple[float, np.ndarray] | None = None
        # the depth sensor's noise: its own stream, so the scene and the pads draw as before
        self._depth_rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xDE9]))
        self._fx: list[float] | None = None
        if tactile_params is None:
            try:  # the same sensor the demonstrations were recorded with
                from pipeline.config import load_section

                tactile_params = load_section("tactile_sensor")
            except Exception:  # noqa: BLE001 - no params.yaml here: the defaults
                tactile_params = TactileSensorParams()
        self.tactile_params = tactile_params
        self.tactile = TactileSensor(self.tactile_params, seed=int(np.random.default_rng(tac_ss).integers(2**31)))
        self._tactile_frame = {pad: 0 for pad in self.tactile.pads}
        poses = self.object_poses()
        self.log = TrialLog(cup_start=poses[0].copy(), context_start=poses[1:].copy())
        self._recorder = TrialRecorder(self.model, self.scene, self.world, self.log)

    # -- clock and motion
    @property
    def now(self) -> float:
        return float(self.data.time) - self.t0

    def set_mocap(self, T: np.ndarray) -> None:
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).reshape(-1))
        self.data.mocap_pos[self._mocap] = T[:3, 3]
        self.data.mocap_quat[self._mocap] = q

    force_limit_n = ROBOT_FORCE_LIMIT  # per finger

    def command_pose(self, T_world_tcp: np.ndarray) -> None:
        self._from = self._mocap_pose()
        self._target = np.asarray(T_world_tcp, float).copy()

    def commanded_pose(self) -> np.ndarray:
        """T_world_tcp the mocap target is at now (where a blocking move starts from)."""
        return self._mocap_pose()

    def _mocap_pose(self) -> np.ndarray:
        T = np.eye(4)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, self.data.mocap_quat[self._mocap])
        T[:3, :3], T[:3, 3] = R.reshape(3, 3), self.data.mocap_pos[self._mocap]
        return T

    def advance(self, dt: float) -> None:
        """Step physics for ``dt`` seconds, the mocap moving linearly to the commanded target."""
        n = max(1, int(round(dt / self.cfg.timestep)))
        T = self._target.copy()  # orientation: the weld follows the (small, limited) step at once
        for i in range(n):
            s = (i + 1) / n
            T[:3, 3] = (1 - s) * self._from[:3, 3] + s * self._target[:3, 3]
            self.set_mocap(T)
            mujoco.mj_step(self.model, self.data)
            if self.world.crush_n is not None:  # a fragile object: every physics step's grip counts
                self._recorder.watch_grip(self.data)
        self._from = self._target.copy()
        self._record()

    def tcp_pose(self) -> np.ndarray:
        return _pose(self.data.xpos[self._hand], self.data.xmat[self._hand])

    def finger_state(self) -> tuple[float, float]:
        opening = float(self.data.qpos[self._jadr[0]] + self.data.qpos[self._jadr[1]])
        force = float(np.mean(np.abs(self.data.actuator_force[self._act])))
        return opening, force

    def finger_target(self) -> float:
        """The fingers' commanded position (each, metres from closed)."""
        return float(np.mean(self.data.ctrl[self._act]))

    def command_fingers(self, target_each_m: float, force_limit_n: float) -> None:
        f = float(np.clip(force_limit_n, 0.0, ROBOT_FORCE_LIMIT))
        self.model.actuator_forcerange[self._act] = [-max(f, 0.5), max(f, 0.5)]
        self.data.ctrl[self._act] = float(np.clip(target_each_m, 0.0, FINGER_TRAVEL))

    # -- sensing
    def render(self) -> np.ndarray:
        return self._frames(depth=False)[0]

    def sensor_depth(self) -> np.ndarray:
        """(camera, H, W) float32 metres, 0 = no return: each camera's depth as the simulated
        depth sensor of the demonstrations measures it (sim.sensor_depth, `simulate.sensor_depth`),
        for a deploy run whose online depth is the sensor's."""
        if self._depth_cache is None or self._depth_cache[0] != self.now:
            rgb, depth = self._frames()
            if self._fx is None:
                self._fx = [float(cam.K[0, 0]) for cam in self.rig().cameras.values()]
            mm = [degrade_depth(depth[c], rgb[c], fx, self._depth_rng, self.cfg.sensor_depth)
                  for c, fx in enumerate(self._fx)]
            self._depth_cache = (self.now, np.stack(mm).astype(np.float32) / 1000.0)
        return self._depth_cache[1]

    def _frames(self, depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """This instant's (rgb, depth); ``depth=False`` may skip the depth pass (None then), which
        halves a step's rendering when only the cameras' colour is read (stereo online depth)."""
        cached = self._frame_cache
        if cached is None or cached[0] != self.now or (depth and cached[2] is None):
            mujoco.mj_forward(self.model, self.data)
            rgb, d, _ = self.renderer.render(self.data, truth=depth)
            self._frame_cache = (self.now, rgb, d)
        return self._frame_cache[1], self._frame_cache[2]

    def tactile_image(self, pad: str) -> np.ndarray:
        i = self.tactile.pads.index(pad)
        forces, poses, _ = self.pads.pad_forces(self.data)
        objs = list(zip(self.object_poses(), [o.shape for o in self.scene.objects]))
        k = self._tactile_frame[pad]
        self._tactile_frame[pad] = k + 1
        return self.tactile.read(pad, k, poses[i], objs, forces[i]).image

    def rig(self) -> Rig:
        cams = rig_cameras(self.model, self.data, self.cfg.camera_names, self.cfg.width, self.cfg.height)
        p = self.tactile_params
        pads = {pad: TactilePad(p.width, p.height, p.mm_per_px) for pad in self.tactile.pads}
        return Rig(cameras=cams, tactile_pads=pads, T_world_robot_base=self.T_world_base.copy())

    # -- truth (the classifier's side only)
    def object_poses(self) -> np.ndarray:
        return np.stack([_pose(self.data.xpos[b], self.data.xmat[b]) for b in self._obj_bodies])

    def _record(self) -> None:
        self._recorder.record(self.data, self.now)

    def close(self) -> None:
        self.renderer.close()


# ----------------------------------------------------------------------------- the judge


def truth_success(world: RobotWorld, stop_reason: str | None = None, completed: bool = False,
                  released: bool | None = None, picks: int = 1) -> dict[str, Any]:
    """Judge a finished trial from simulator truth with the task world's judge: ``outcome`` is
    "success", "process_failure" (no coherent trajectory: safety stop, collision, drop during the
    carry, stall) or "outcome_failure" (the motion completed and the object was released, but
    it ended wrong), with a ``reason`` and the figures (sim/judge.py).

    ``released``: whether the runner opened the gripper on the object (None: it did when the
    loop ``completed``); ``picks``: the trial's picks (tasks.<task>.picks), for a world whose
    trial is more than one pick (sim/tasks/texture_sort.py)."""
    _, pad_obj = world.pads.world_forces(world.data)
    trial = Trial(scene=world.scene, final_poses=world.object_poses(), log=world.log, stop_reason=stop_reason,
                  completed=bool(completed), released=bool(completed if released is None else released),
                  still_held=bool(np.any(pad_obj == 0)), movable_context=world.world.movable_context,
                  picks=int(picks))
    return world.world.judge(trial)
