"""Pour-tilt: the scripted demonstrator pours from a hand-held vessel into a target.

    wait -> approach (arched) -> descend -> close -> lift -> carry (arched) -> tilt -> pour
         -> untilt -> back (arched) -> place -> release -> retreat -> rest

The grasp, the set-down and the let-go are pick-carry-place's (sim/pick_carry_place.py, which
this script extends), the hand closing across the vessel's upright handle (its x). The lift
raises the vessel's bottom clear of the target's top; the carry turns it the least way to face
its spout at the target (``scene.place_on``) and brings the spout's tip over the target's axis,
``over_m`` above the vessel's bottom clearance. The tilt tips the vessel about the tip (a
person pivots on the spout) by the episode's angle; the pour keeps tipping a little further
(``pour_extra_deg``: the level drops, and a hand never stops dead); the untilt sets it
upright, and it is carried back to where it stood and put down there.

Where the vessel sits in the hand is measured when the carry starts. The vessel world says
where its spout's tip is (``spout_tip``, vessel body frame), its bottom's corners
(``bottom_corners``) and the target's top above the table (``support_top``).
"""

from __future__ import annotations

import math

import numpy as np

from sim.demonstrator import Segment, axis_angle, hand_quat, min_jerk, quat_to_mat, turn_mocap_about, wrap_pi, yaw_of
from sim.pick_carry_place import PickCarryPlace, Style, draw_style
from sim.sweep_push import wrap_near_zero

NOMINAL = {
    "approach": 0.70, "descend": 0.40, "close": 0.38, "lift": 0.42, "carry": 0.85, "tilt": 1.50,
    "pour": 1.00, "untilt": 1.30, "back": 0.85, "place": 0.45, "release": 0.26, "retreat": 0.45,
}
ORDER = ["wait", *NOMINAL, "rest"]
# A person tips a pot slowly, and the labels need it: the dataset's cleaning bridges rotation
# steps past dataset.max_step_rotation_deg (10 deg a frame at 20 fps) as registration faults,
# so a 0.7 s tilt (up to 22 deg a frame) lost its turn. The tilt and the untilt last at least
# what keeps a min-jerk turn's peak (1.875 x its mean rate) under this.
MAX_TILT_RATE_DEG_S = 150.0


class PourTilt(PickCarryPlace):
    """Drives the gripper of ``scene`` through one pour (``reset(data)``, then ``apply(t, data)``
    before every physics step)."""

    phases = ORDER
    spout_tip = np.zeros(3)
    bottom_corners = np.zeros((1, 3))
    support_top = 0.0
    tilt_deg = (80.0, 95.0)  # how far the vessel tips at the tilt's end
    pour_extra_deg = (3.0, 8.0)  # ... and further through the pour
    over_m = (0.005, 0.02)  # the vessel's bottom this far over the target's top at the pour
    aim_beyond_m = (0.0, 0.015)  # the tip this far past the target's axis, along the spout
    dip_to_m = (0.012, 0.022)  # the tip comes down to this far over the target's top as it tilts

    def __init__(self, scene, *args, **kwargs) -> None:
        super().__init__(scene, *args, **kwargs)
        # the set-down is on the table: the descent stops when the vessel touches it
        table = self.model.geom("table_top").id
        self._target_geoms = {table}
        self._pivot = None  # the spout's tip in the commanded hand frame, taken when the tilt starts
        self._axis = np.array([1.0, 0.0, 0.0])

    def _draw_style(self, rng, cfg, duration) -> Style:
        style = draw_style(rng, cfg, duration, nominal=NOMINAL)
        self._tilt = math.radians(float(rng.uniform(*self.tilt_deg)))
        self._extra = math.radians(float(rng.uniform(*self.pour_extra_deg)))
        self._over = float(rng.uniform(*self.over_m))
        self._beyond = float(rng.uniform(*self.aim_beyond_m))
        self._aim_yaw = math.radians(float(rng.normal(0.0, 3.0)))
        self._dip_to = float(rng.uniform(*self.dip_to_m))
        for name, angle in (("tilt", self._tilt), ("untilt", self._tilt + self._extra)):
            style.durations[name] = max(style.durations[name], 1.875 * math.degrees(angle) / MAX_TILT_RATE_DEG_S)
        return style

    def _bottom(self, data) -> float:
        R, p = data.xmat[self._cup_body].reshape(3, 3), data.xpos[self._cup_body]
        return float(np.min(self.bottom_corners @ R[2] + p[2]))

    def _enter(self, name: str, t: float, data) -> None:
        s = self.style
        t0, t1 = self.t_start[name], self.t_start[name] + s.durations.get(name, 1e-3)
        p_now, yaw_now = self._last_cmd
        if name == "approach":
            tool_yaw = yaw_of(data.xquat[self._cup_body])
            yaw = wrap_near_zero(tool_yaw + 0.15 * s.yaw_grasp)  # the fingers close along the pot's x
            self._yaw_grasp = yaw
            self.grasp = self._cup_pos(data) + np.array([s.aim_xy[0], s.aim_xy[1], s.grasp_dz])
            self._segs[name] = Segment(t0, t1, p_now, self.grasp + np.array([0, 0, s.approach_height]), yaw_now, yaw,
                                       arc=s.arc_height)
            self._q_open = min(self.scene.manipulated.half_width + s.open_clearance, self.spec.finger_travel)
        elif name == "lift":
            lift = max(self.support_top + s.carry_clearance - self._bottom(data), 0.0)
            self._segs[name] = Segment(t0, t1, p_now, p_now + np.array([0, 0, lift]), yaw_now, yaw_now)
        elif name == "carry":
            goal, yaw_pour = self._pour_pose(data, p_now, yaw_now)
            self._segs[name] = Segment(t0, t1, p_now, goal, yaw_now, yaw_pour, arc=s.arc_height)
        elif name in ("tilt", "pour", "untilt"):
            self._segs[name] = Segment(t0, t1, p_now, p_now, yaw_now, yaw_now)
        elif name == "back":
            self.place = self.grasp + np.array([s.place_xy[0], s.place_xy[1], 0.0])
            above = self.place + np.array([0.0, 0.0, 0.02])
            self._segs[name] = Segment(t0, t1, p_now, above, yaw_now, self._yaw_grasp, arc=s.arc_height)
        else:
            super()._enter(name, t, data)
            return
        self.events[name] = t

    def _pour_pose(self, data, p_cmd: np.ndarray, yaw_cmd: float) -> tuple[np.ndarray, float]:
        """The hand's pose that faces the spout at the target and puts its tip over the target's
        axis (``aim_beyond_m`` past it), the vessel's bottom ``over_m`` above the target's top."""
        R_cmd = quat_to_mat(hand_quat(yaw_cmd, *self.style.tilt))
        R_tool = data.xmat[self._cup_body].reshape(3, 3)
        p_tool = data.xpos[self._cup_body]
        tip = R_tool @ self.spout_tip + p_tool
        tip_in_hand = R_cmd.T @ (tip - p_cmd)
        target = data.xpos[self._target_body]
        heading = math.atan2(R_tool[1, 1], R_tool[0, 1])  # the spout's heading (tool +y), now
        bearing = math.atan2(target[1] - p_tool[1], target[0] - p_tool[0])
        yaw_pour = yaw_cmd + wrap_pi(bearing - heading) + self._aim_yaw
        R_hand = quat_to_mat(hand_quat(yaw_pour, *self.style.tilt))
        h = np.array([math.cos(bearing), math.sin(bearing), 0.0])
        goal_tip = target + h * self._beyond
        drop = tip[2] - self._bottom(data)  # the tip's height over the vessel's bottom
        goal_tip[2] = self.support_top + self._over + drop
        return goal_tip - R_hand @ tip_in_hand, yaw_pour

    def _tilt_angle(self, t: float) -> tuple[float, float]:
        """The pour's angle at ``t``, and how far in (0..1) the tip has dipped."""
        s = self.style
        u = {n: (t - self.t_start[n]) / max(s.durations[n], 1e-3) for n in ("tilt", "pour", "untilt")}
        if self.phase == "tilt":
            m = float(min_jerk(u["tilt"]))
            return self._tilt * m, m
        if self.phase == "pour":
            return self._tilt + self._extra * float(min_jerk(u["pour"])), 1.0
        m = 1.0 - float(min_jerk(u["untilt"]))
        return (self._tilt + self._extra) * m, m

    def apply(self, t: float, data) -> None:
        """The plan, then the pour's turn about the spout's tip (tilt, pour, untilt)."""
        super().apply(t, data)
        if self.phase not in ("tilt", "pour", "untilt"):
            return
        if self._pivot is None:
            p, yaw = self._last_cmd
            R_cmd = quat_to_mat(hand_quat(yaw, *self.style.tilt))
            R_tool = data.xmat[self._cup_body].reshape(3, 3)
            tip = R_tool @ self.spout_tip + data.xpos[self._cup_body]
            self._pivot = R_cmd.T @ (tip - p)
            h = R_tool[:, 1].copy()
            h[2] = 0.0
            h /= np.linalg.norm(h)
            self._axis = np.cross([0.0, 0.0, 1.0], h)  # tips the vessel's top towards the spout
            # as it tips, the tip comes down towards the target's top (the body swings up over it)
            self._dip = max(float(tip[2]) - self.support_top - self._dip_to, 0.0)
        angle, dipped = self._tilt_angle(t)
        turn_mocap_about(data, self._mocap, self._pivot, axis_angle(self._axis, angle))
        data.mocap_pos[self._mocap] -= np.array([0.0, 0.0, self._dip * dipped])
