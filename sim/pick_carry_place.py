"""Pick-carry-place: the scripted human demonstrator's reusable script (Stack and Weight Sort
use it; a task world names another script as its ``demonstrator``).

A person moving a hand-held gripper like people do, through

    wait -> approach (arched) -> descend -> close -> lift -> hold -> carry (arched) -> place
         -> release -> retreat -> rest

with, drawn once per episode from a seeded Generator: an overall speed factor, per-segment
timing noise, the grasp yaw and a small wrist tilt, aiming and placing errors, grip force and
the tremor (sim/demonstrator.py).

Parts are closed loop the way a person's are: each finger closes until its pad touches the
object (lightly, so it is not shoved), then both squeeze to the episode's grip force; the
place target accounts for where the object actually sits in the hand (measured when the carry
starts); the descent stops when the object touches the target surface. The segment plan is
compressed to fit the episode duration, so short test episodes still complete the task.

The recorded ``demonstrator_pose`` is the gripper body itself (it lags the mocap target
slightly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from sim.config import DemoStyleConfig
from sim.contacts import PadForceReader
from sim.demonstrator import Segment as _Seg
from sim.demonstrator import quat_to_mat, yaw_of, hand_quat, min_jerk, tremor_signal
from sim.scenes import Scene

# Nominal segment durations (seconds at speed 1).
NOMINAL = {
    "approach": 0.70, "descend": 0.40, "close": 0.38, "lift": 0.42, "hold": 0.14,
    "carry": 0.72, "place": 0.45, "release": 0.26, "retreat": 0.45,
}
ORDER = ["wait", *NOMINAL, "rest"]
END_MARGIN_S = 0.25  # at least this much rest at the end of an episode
MIN_WAIT_S = 0.05
TOUCH_N = 0.15  # pad normal force that counts as "touching"


@dataclass(frozen=True)
class Style:
    """One episode's demonstrator, drawn by ``draw_style``."""

    speed: float
    tremor_mm: float
    grip_force_n: float
    yaw_grasp: float
    yaw_place_delta: float
    tilt: tuple[float, float]
    aim_xy: tuple[float, float]
    place_xy: tuple[float, float]
    grasp_dz: float  # grasp point above the cup centre
    approach_height: float
    carry_clearance: float
    arc_height: float
    open_clearance: float  # pad-to-cup clearance per side when open
    q_start: float  # finger opening (per finger) while waiting
    durations: dict[str, float]

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


def draw_style(rng: np.random.Generator, cfg: DemoStyleConfig, duration: float,
               heavy_after_lift: bool = False, nominal: dict[str, float] | None = None) -> Style:
    """One episode's style; ``nominal`` names the script's segments and their durations at
    speed 1 (default: pick-carry-place's ``NOMINAL``)."""
    speed = float(rng.uniform(*cfg.speed_scale))
    durs = {}
    for name, d in (NOMINAL if nominal is None else nominal).items():
        noise = float(np.clip(1.0 + cfg.timing_noise * rng.standard_normal(), 0.6, 1.5))
        # a heavy cup, once felt, is carried a little more carefully
        slow = 1.12 if heavy_after_lift and name in ("hold", "carry", "place") else 1.0
        durs[name] = d * noise * slow / speed
    wait = float(rng.uniform(0.08, 0.35)) / speed
    motion = sum(durs.values())
    avail = duration - END_MARGIN_S - MIN_WAIT_S
    if motion + wait > avail:  # compress to fit a short episode
        k = max(avail, 0.2) / (motion + wait)
        durs = {n: v * k for n, v in durs.items()}
        wait *= k
    durs = {"wait": max(wait, 0.0), **durs}
    # Wrist tilt mostly about the closing axis (pads stay vertical); tilting the closing axis
    # itself would make the cup rotate in the grasp against the table's friction.
    tilt = np.radians(cfg.tilt_deg) * rng.uniform(-1, 1, 2) * np.array([1.0, 0.2])
    aim = rng.normal(0, cfg.aim_error_mm / 1000.0, 2).clip(-0.006, 0.006)
    place = rng.normal(0, cfg.place_error_mm / 1000.0, 2)
    return Style(
        speed=speed,
        tremor_mm=float(rng.uniform(*cfg.tremor_mm)),
        grip_force_n=float(rng.uniform(*cfg.grip_force_n)),
        yaw_grasp=float(np.radians(rng.uniform(*cfg.yaw_deg))),
        yaw_place_delta=float(np.radians(rng.uniform(-12, 12))),
        tilt=(float(tilt[0]), float(tilt[1])),
        aim_xy=(float(aim[0]), float(aim[1])),
        place_xy=(float(place[0]), float(place[1])),
        grasp_dz=float(rng.uniform(0.0, 0.012)),
        approach_height=float(rng.uniform(0.07, 0.11)),
        carry_clearance=float(rng.uniform(0.035, 0.06)),
        arc_height=float(rng.uniform(0.01, 0.04)),
        open_clearance=float(rng.uniform(0.009, 0.014)),
        q_start=float(rng.uniform(0.015, 0.045)),
        durations=durs,
    )


class PickCarryPlace:
    """Drives the gripper of ``scene`` through one pick-and-place. Call ``reset(data)`` once,
    then ``apply(t, data)`` before every physics step (t = seconds since frame 0)."""

    phases = ORDER

    def __init__(self, scene: Scene, model: mujoco.MjModel, rng: np.random.Generator,
                 cfg: DemoStyleConfig, duration: float, pad_reader: PadForceReader) -> None:
        self.scene, self.model = scene, model
        self.spec = scene.gripper
        self.style = self._draw_style(rng, cfg, duration)
        self.duration = duration
        self.pads = pad_reader
        self.dt = dt = model.opt.timestep
        self._tremor = tremor_signal(rng, int(math.ceil((duration + 1.0) / dt)) + 2, dt,
                                     self.style.tremor_mm / 1000.0)
        t, self.t_start = 0.0, {}
        for name in self.phases[:-1]:
            self.t_start[name] = t
            t += self.style.durations[name]
        self.t_start["rest"] = t
        self.phase: str | None = None
        self._segs: dict[str, _Seg] = {}
        self._mocap = int(model.body(self.spec.mocap_body).mocapid[0])
        self._act = [model.actuator(a).id for a in self.spec.actuators]
        self._jnt_adr = [model.jnt_qposadr[model.joint(j).id] for j in self.spec.finger_joints]
        self._cup_body = model.body(scene.manipulated.body).id
        self._target = scene.object(scene.place_on)
        self._target_body = model.body(self._target.body).id
        self._cup_geoms = {g for g in range(model.ngeom) if model.geom_bodyid[g] == self._cup_body}
        self._target_geoms = {g for g in range(model.ngeom) if model.geom_bodyid[g] == self._target_body}
        self.events: dict[str, float] = {}
        self._finger_target = np.zeros(2)
        self._latched = None  # (time, finger q) once both pads touch
        self._touch: list[float | None] = [None, None]  # finger q at each pad's first touch
        self._placed_z = None
        self._open_start = None
        self._last_cmd = None

    # ------------------------------------------------------------------ plan pieces

    def _draw_style(self, rng: np.random.Generator, cfg: DemoStyleConfig, duration: float) -> Style:
        return draw_style(rng, cfg, duration, heavy_after_lift=self.scene.manipulated.mass_kg > 0.1)

    def _phase_at(self, t: float) -> str:
        name = "wait"
        for n in self.phases:
            if t >= self.t_start[n]:
                name = n
        return name

    def _cup_pos(self, data) -> np.ndarray:
        return data.xpos[self._cup_body].copy()

    def _enter(self, name: str, t: float, data) -> None:
        s = self.style
        t0, t1 = self.t_start[name], self.t_start[name] + s.durations.get(name, 1e-3)
        p_now, yaw_now = self._last_cmd
        if name == "approach":
            self.grasp = self._cup_pos(data) + np.array([s.aim_xy[0], s.aim_xy[1], s.grasp_dz])
            pre = self.grasp + np.array([0, 0, s.approach_height])
            self._segs[name] = _Seg(t0, t1, p_now, pre, yaw_now, s.yaw_grasp, arc=s.arc_height)
            r = self.scene.manipulated.half_width
            self._q_open = min(r + s.open_clearance, self.spec.finger_travel)
        elif name == "descend":
            self._segs[name] = _Seg(t0, t1, p_now, self.grasp, yaw_now, yaw_now)
        elif name == "lift":
            target_top = self._carry_over_top()
            cup_bottom = self.grasp[2] - s.grasp_dz - self.scene.manipulated.top_z_offset
            lift = max(target_top - cup_bottom, 0.0) + s.carry_clearance
            self._segs[name] = _Seg(t0, t1, p_now, p_now + np.array([0, 0, lift]), yaw_now, yaw_now)
        elif name == "carry":
            # Where the cup sits relative to the commanded hand pose (includes weld sag/slip).
            R_cmd = quat_to_mat(hand_quat(yaw_now, *s.tilt))
            offset = R_cmd.T @ (self._cup_pos(data) - p_now)
            tgt_pos = data.xpos[self._target_body].copy()
            tgt_R = data.xmat[self._target_body].reshape(3, 3)
            half = np.asarray(self._target.shape["half_extents"][:2])
            margin = 0.012 if self._target.shape["half_extents"][2] > 0.02 else 0.02
            local = np.clip(np.asarray(s.place_xy), -(half - margin), half - margin)
            cup_goal = tgt_pos + tgt_R @ np.array([local[0], local[1], 0.0])
            cup_goal[2] = tgt_pos[2] + self._target.top_z_offset + self.scene.manipulated.top_z_offset
            yaw_place = yaw_now + s.yaw_place_delta
            R_place = quat_to_mat(hand_quat(yaw_place, *s.tilt))
            self.place = cup_goal - R_place @ offset
            above = self.place.copy()
            above[2] = max(p_now[2], self.place[2] + 0.02)
            self._segs[name] = _Seg(t0, t1, p_now, above, yaw_now, yaw_place, arc=s.arc_height)
        elif name == "place":
            # aim 4 mm below the computed contact height; the descent stops at contact
            self._segs[name] = _Seg(t0, t1, p_now, self.place - np.array([0, 0, 0.004]), yaw_now, yaw_now)
        elif name == "retreat":
            back = p_now + np.array([0.3 * (self.start_pos[0] - p_now[0]), 0.06, 0.15])
            self._segs[name] = _Seg(t0, t1, p_now, back, yaw_now, 0.5 * (yaw_now + self.start_yaw))
        self.events[name] = t

    def _carry_over_top(self) -> float:
        """The height the carried object's bottom clears (plus the style's clearance): the target's top."""
        return self._target.pos[2] + self._target.top_z_offset

    def _tilt_weight(self, t: float) -> float:
        """The wrist tilt comes in during the approach (the start pose is upright)."""
        t0 = self.t_start["approach"]
        return float(min_jerk((t - t0) / max(self.style.durations["approach"], 1e-3)))

    # ------------------------------------------------------------------ control

    def reset(self, data: mujoco.MjData) -> None:
        """Read the start pose (the mocap body's) and set the waiting finger opening."""
        self.start_pos = data.mocap_pos[self._mocap].copy()
        self.start_yaw = yaw_of(data.mocap_quat[self._mocap])
        self._last_cmd = (self.start_pos.copy(), self.start_yaw)
        self._finger_target[:] = self.style.q_start
        self._q_open = self.style.q_start
        for a in self._act:
            data.ctrl[a] = self.style.q_start

    def apply(self, t: float, data: mujoco.MjData) -> None:
        name = self._phase_at(t)
        if name != self.phase:
            self.phase = name
            self._phase_q0 = self._finger_target.copy()
            self._enter(name, t, data)
        s = self.style
        seg = self._segs.get(name)
        pos, yaw = seg.at(t) if seg is not None else self._last_cmd
        pos = np.array(pos, float)

        # ---- fingers
        t0, d = self.t_start[name], max(s.durations.get(name, 1e-3), 1e-3)
        u = (t - t0) / d
        kp = self.spec.finger_kp
        if name == "approach":
            self._finger_target[:] = self._phase_q0 + (self._q_open - self._phase_q0) * min_jerk(u / 0.7)
        elif name == "close":
            # Each finger closes until its pad touches (a light touch, like compliant human
            # fingers: the cup is not shoved), then both squeeze to the grip force together.
            q = np.array([data.qpos[a] for a in self._jnt_adr])
            if self._latched is None:
                closing = self._q_open * (1.0 - min_jerk(u / 0.65))
                n = self.pads.normal_forces(data)
                for i in range(2):
                    if self._touch[i] is None and n[i] > TOUCH_N:
                        self._touch[i] = float(q[i])
                    self._finger_target[i] = closing if self._touch[i] is None else self._touch[i] - TOUCH_N / kp
                if all(v is not None for v in self._touch) or u >= 0.95:
                    q_touch = np.array([q[i] if v is None else v for i, v in enumerate(self._touch)])
                    self._latched = (t, q_touch)
                    self.events["contact"] = t
            if self._latched is not None:
                tl, q_touch = self._latched
                squeeze = s.grip_force_n * min_jerk((t - tl) / 0.12)
                self._finger_target[:] = np.clip(q_touch - squeeze / kp, 0.0, self.spec.finger_travel)
        elif name == "place":
            if self._placed_z is None and self._cup_touches_target(data):
                self._placed_z = min(pos[2], self._last_cmd[0][2]) + 0.0015
                self.events["placed"] = t
            if self._placed_z is not None:
                pos[2] = self._placed_z
        elif name == "release":
            if self._placed_z is not None:
                pos[2] = self._placed_z
            if self._open_start is None:
                self._open_start = self._finger_target.copy()
            r = self.scene.manipulated.half_width
            q_rel = min(r + 0.014, self.spec.finger_travel)
            self._finger_target[:] = self._open_start + (q_rel - self._open_start) * min_jerk(u)
        self._last_cmd = (pos.copy(), yaw)

        # ---- write the command (tremor on top of the plan)
        k = min(int(round(t / self.dt)), len(self._tremor) - 1)
        data.mocap_pos[self._mocap] = pos + self._tremor[k]
        w = self._tilt_weight(t)
        data.mocap_quat[self._mocap] = hand_quat(yaw, s.tilt[0] * w, s.tilt[1] * w)
        for i, a in enumerate(self._act):
            data.ctrl[a] = self._finger_target[i]

    def _cup_touches_target(self, data) -> bool:
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in self._cup_geoms and g2 in self._target_geoms) or (
                    g2 in self._cup_geoms and g1 in self._target_geoms):
                return True
        return False
