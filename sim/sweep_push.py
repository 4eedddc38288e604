"""Sweep-push: the scripted demonstrator pushes a context object with a hand-held tool.

    wait -> approach (arched) -> descend -> close -> lift -> hold -> reach (arched) -> lower
         -> push -> raise -> rest

The grasp is pick-carry-place's (sim/pick_carry_place.py, which this script extends): the
fingers open around the tool's upright handle, close until each pad touches, then squeeze to
the episode's grip force. The hand's closing axis is set across the tool's head (along the
push), so the push loads the pads' faces and not their friction. Then the tool is lifted clear
of the object, carried to just behind it, its head lowered to a few millimetres above the
table, pushed along the scene's direction (``scene.extra["push_dir_rad"]``) for the scene's
length (``push_m``) plus the gap to the object, lifted away and kept in hand.

Where the tool sits in the hand is measured when the reach starts (as pick-carry-place
measures the cup at its carry), so weld sag and slip in the grasp are accounted for. The tool
world says where its head is: subclass and set ``head_centre`` (tool body frame), the head's
bottom ``head_corners`` and ``face_depth`` (head centre to its pushing face); the pushed
object is ``scene.place_on``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.demonstrator import Segment, hand_quat, quat_to_mat, yaw_of
from sim.pick_carry_place import PickCarryPlace, Style, draw_style

NOMINAL = {
    "approach": 0.70, "descend": 0.40, "close": 0.38, "lift": 0.40, "hold": 0.14,
    "reach": 0.80, "lower": 0.45, "push": 1.10, "raise": 0.50,
}
ORDER = ["wait", *NOMINAL, "rest"]


@dataclass(frozen=True)
class SweepStyle(Style):
    """Pick-carry-place's style plus how this person sweeps."""

    head_low_m: float = 0.005  # the head's lowest corner above the table while pushing
    gap_m: float = 0.03  # head face to object when the head comes down
    push_error_m: float = 0.0  # pushed this much further (or shorter) than the scene asks
    lateral_m: float = 0.0  # aim across the push direction
    push_yaw_error: float = 0.0  # the head's yaw off square to the direction (rad)


def wrap_near_zero(yaw: float) -> float:
    """``yaw`` + k*pi nearest 0: a two-finger grasp (and a two-faced head) is the same turned
    half a turn, and a person keeps the forearm behind the hand."""
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class SweepPush(PickCarryPlace):
    """Drives the gripper of ``scene`` through one sweep (``reset(data)``, then ``apply(t, data)``
    before every physics step)."""

    phases = ORDER
    head_centre = np.zeros(3)
    head_corners = np.zeros((1, 3))
    face_depth = 0.0
    closing_axis_yaw = math.pi / 2  # the fingers close along the tool's y (its head's normal)

    def _draw_style(self, rng, cfg, duration) -> SweepStyle:
        base = draw_style(rng, cfg, duration, nominal=NOMINAL)
        return SweepStyle(**base.__dict__, head_low_m=float(rng.uniform(0.003, 0.007)),
                          gap_m=float(rng.uniform(0.02, 0.04)), push_error_m=float(rng.normal(0.0, 0.01)),
                          lateral_m=float(rng.normal(0.0, 0.004)),
                          push_yaw_error=float(np.radians(rng.normal(0.0, 3.0))))

    def _direction(self) -> np.ndarray:
        phi = float(self.scene.extra["push_dir_rad"])
        return np.array([math.cos(phi), math.sin(phi), 0.0])

    def _enter(self, name: str, t: float, data) -> None:
        s = self.style
        t0, t1 = self.t_start[name], self.t_start[name] + s.durations.get(name, 1e-3)
        p_now, yaw_now = self._last_cmd
        if name == "approach":
            # the closing axis at closing_axis_yaw from the tool's x (the broom: its head's normal)
            tool_yaw = yaw_of(data.xquat[self._cup_body])
            yaw = wrap_near_zero(tool_yaw + self.closing_axis_yaw + 0.15 * s.yaw_grasp)
            self.grasp = self._cup_pos(data) + np.array([s.aim_xy[0], s.aim_xy[1], s.grasp_dz])
            pre = self.grasp + np.array([0, 0, s.approach_height])
            self._segs[name] = Segment(t0, t1, p_now, pre, yaw_now, yaw, arc=s.arc_height)
            self._q_open = min(self.scene.manipulated.half_width + s.open_clearance, self.spec.finger_travel)
        elif name == "descend":
            self._segs[name] = Segment(t0, t1, p_now, self.grasp, yaw_now, yaw_now)
        elif name == "lift":
            self._segs[name] = Segment(t0, t1, p_now, p_now + np.array([0, 0, self._clear_height(data)]),
                                       yaw_now, yaw_now)
        elif name == "reach":
            self.push_start, yaw_push = self._push_start(data, p_now, yaw_now)
            above = self.push_start.copy()
            above[2] = max(p_now[2], self.push_start[2] + self._clear_height(data))
            self._segs[name] = Segment(t0, t1, p_now, above, yaw_now, yaw_push, arc=s.arc_height)
        elif name == "lower":
            self._segs[name] = Segment(t0, t1, p_now, self.push_start, yaw_now, yaw_now)
        elif name == "push":
            travel = s.gap_m + float(self.scene.extra["push_m"]) + s.push_error_m
            self._segs[name] = Segment(t0, t1, p_now, p_now + self._direction() * travel, yaw_now, yaw_now)
        elif name == "raise":
            away = p_now + np.array([0.0, 0.0, 0.10]) - self._direction() * 0.02
            self._segs[name] = Segment(t0, t1, p_now, away, yaw_now, yaw_now)
        self.events[name] = t

    def _head_low(self, data) -> float:
        R, p = data.xmat[self._cup_body].reshape(3, 3), data.xpos[self._cup_body]
        return float(np.min(self.head_corners @ R[2] + p[2]))

    def _clear_height(self, data) -> float:
        """How far to raise the head so it clears the pushed object's top."""
        top = data.xpos[self._target_body][2] + self._target.top_z_offset
        return max(top + self.style.carry_clearance - self._head_low(data), 0.0)

    def _push_start(self, data, p_cmd: np.ndarray, yaw_cmd: float) -> tuple[np.ndarray, float]:
        """The hand's pose that puts the head square to the direction, just behind the object,
        its lowest corner ``head_low_m`` above the table (from where the tool sits in the hand)."""
        s = self.style
        R_cmd = quat_to_mat(hand_quat(yaw_cmd, *s.tilt))
        R_tool = data.xmat[self._cup_body].reshape(3, 3)
        head = R_tool @ self.head_centre + data.xpos[self._cup_body]
        off_head = R_cmd.T @ (head - p_cmd)
        R_rel = R_cmd.T @ R_tool  # the tool in the hand
        d = self._direction()
        phi = math.atan2(d[1], d[0])
        # the hand yaw that turns the tool's y (its head's normal) onto the direction
        heading_in_hand = math.atan2(R_rel[1, 1], R_rel[0, 1])
        yaw_push = wrap_near_zero(phi - heading_in_hand + s.push_yaw_error)
        R_hand = quat_to_mat(hand_quat(yaw_push, *s.tilt))
        R_goal = R_hand @ R_rel
        obj = data.xpos[self._target_body]
        obj_yaw = yaw_of(data.xquat[self._target_body]) - phi
        hx, hy = self._target.shape["half_extents"][:2]
        extent = hx * abs(math.cos(obj_yaw)) + hy * abs(math.sin(obj_yaw))
        across = np.array([-d[1], d[0], 0.0])
        goal = obj - d * (extent + self.face_depth + s.gap_m) + across * s.lateral_m
        goal[2] = s.head_low_m - float(np.min((self.head_corners - self.head_centre) @ R_goal[2]))
        return goal - R_hand @ off_head, yaw_push
