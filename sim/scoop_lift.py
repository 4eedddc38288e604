"""Scoop-lift: the scripted demonstrator slides a hand-held scoop under an object and lifts it.

    wait -> approach (arched) -> descend -> close -> lift -> reach (arched) -> lower -> push
         -> raise -> present -> rest

The grasp, the carry to the object and the lowering are sweep-push's (sim/sweep_push.py, which
this script extends): the hand closes across the bowl on the upright handle, lifts
the scoop clear, turns it (the least turn) until its open side faces the scene's direction
(``scene.extra["scoop_dir_rad"]``) and sets its base flat on the support (``support``, e.g. the
plate) just behind the object. Then the base slides forward up to the support's rim
(``rim_stop_m`` short of it), the object, held by the rim, climbs the thin front lip, and the
scoop rises while the bowl tips back about its back edge (the object rolls to the back wall);
then it is held still.

The tool world says where its bowl is: subclass and set ``bowl_centre`` (tool body frame, the
base's centre), the base's bottom ``bowl_corners``, ``front_depth`` (bowl centre to its open
edge) and ``support`` (the object the base slides on); the scooped object is ``scene.place_on``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim.demonstrator import Segment, axis_angle, hand_quat, min_jerk, quat_to_mat, turn_mocap_about, wrap_pi
from sim.pick_carry_place import draw_style
from sim.sweep_push import SweepPush, SweepStyle

# No pause at the lift's top (sweep-push's "hold"): a scoop held still in the air is how a
# demonstration ends, and a policy that learnt to pause there ended its trials on the hold rule's
# rest right after the lift (4 and 5 of 10 trials in two val runs)
NOMINAL = {
    "approach": 0.70, "descend": 0.40, "close": 0.38, "lift": 0.40,
    "reach": 0.80, "lower": 0.45, "push": 0.90, "raise": 0.80, "present": 1.30,
}
ORDER = ["wait", *NOMINAL, "rest"]


class ScoopLift(SweepPush):
    """Drives the gripper of ``scene`` through one scoop (``reset(data)``, then ``apply(t, data)``
    before every physics step)."""

    phases = ORDER
    bowl_centre = np.zeros(3)
    bowl_corners = np.zeros((1, 3))
    front_depth = 0.0
    support = ""
    # the fingers close across the bowl (along the tool's x): the scoop pushes away from the
    # person, so closing along it would turn the hand a quarter turn, where a two-finger grasp
    # flips half round (wrap_near_zero) and swept the open fingers through the handle (3 of 40)
    closing_axis_yaw = 0.0
    raise_m = (0.09, 0.11)  # how high the scoop rises with the object
    rim_stop_m = 0.003  # the front edge stops this short of the support's rim
    pitch_back_deg = (8.0, 12.0)  # the bowl tips back by this as it rises, so the object rolls to its back

    def __init__(self, scene, *args, **kwargs) -> None:
        # sweep-push's names for the tool's working part
        self.head_centre, self.head_corners, self.face_depth = self.bowl_centre, self.bowl_corners, self.front_depth
        super().__init__(scene, *args, **kwargs)
        self._support_body = self.model.body(scene.object(self.support).body).id
        self._pivot = None  # the base's back edge in the hand, taken when the raise starts

    def _draw_style(self, rng, cfg, duration) -> SweepStyle:
        base = draw_style(rng, cfg, duration, nominal=NOMINAL)
        style = SweepStyle(**base.__dict__, head_low_m=float(rng.uniform(-0.0015, 0.0)),
                           gap_m=float(rng.uniform(0.008, 0.018)), push_error_m=-float(abs(rng.normal(0.0, 0.002))),
                           lateral_m=float(rng.normal(0.0, 0.003)),
                           push_yaw_error=float(np.radians(rng.normal(0.0, 3.0))))
        self._raise = float(rng.uniform(*self.raise_m))
        self._pitch_back = math.radians(float(rng.uniform(*self.pitch_back_deg)))
        # the base must sit flat on the support: no wrist tilt about the closing axis
        return replace(style, tilt=(0.0, style.tilt[1] * 0.5))

    def _direction(self) -> np.ndarray:
        phi = float(self.scene.extra["scoop_dir_rad"])
        return np.array([math.cos(phi), math.sin(phi), 0.0])

    def _enter(self, name: str, t: float, data) -> None:
        if name not in ("push", "raise"):
            super()._enter(name, t, data)
            return
        s = self.style
        t0, t1 = self.t_start[name], self.t_start[name] + s.durations.get(name, 1e-3)
        p_now, yaw_now = self._last_cmd
        if name == "push":
            # slide the base's front edge up to the rim (``rim_stop_m`` short of it): the object,
            # held there by the rim, climbs the lip onto the base
            front = p_now + quat_to_mat(hand_quat(yaw_now, *s.tilt)) @ self._edge_in_hand(data, p_now, yaw_now, 1.0)
            travel = self._to_rim(front[:2]) + s.push_error_m
            self._segs[name] = Segment(t0, t1, p_now, p_now + self._direction() * travel, yaw_now, yaw_now)
        else:
            self._segs[name] = Segment(t0, t1, p_now, p_now + np.array([0.0, 0.0, self._raise]), yaw_now, yaw_now)
        self.events[name] = t

    def _push_start(self, data, p_cmd: np.ndarray, yaw_cmd: float) -> tuple[np.ndarray, float]:
        """The hand's pose that puts the bowl's open side towards the object, its front edge
        ``gap_m`` behind it and its base ``head_low_m`` above the support's top (from where the
        tool sits in the hand)."""
        s = self.style
        R_cmd = quat_to_mat(hand_quat(yaw_cmd, *s.tilt))
        R_tool = data.xmat[self._cup_body].reshape(3, 3)
        bowl = R_tool @ self.bowl_centre + data.xpos[self._cup_body]
        off_bowl = R_cmd.T @ (bowl - p_cmd)
        R_rel = R_cmd.T @ R_tool  # the tool in the hand
        d = self._direction()
        phi = math.atan2(d[1], d[0])
        heading = yaw_cmd + math.atan2(R_rel[1, 1], R_rel[0, 1])  # the bowl's open side (tool +y), now
        yaw_push = yaw_cmd + wrap_pi(phi - heading) + s.push_yaw_error  # the least turn: the bowl is one-sided
        R_hand = quat_to_mat(hand_quat(yaw_push, *s.tilt))
        R_goal = R_hand @ R_rel
        obj = data.xpos[self._target_body]
        across = np.array([-d[1], d[0], 0.0])
        goal = obj - d * (self._target.shape["radius"] + self.front_depth + s.gap_m) + across * s.lateral_m
        support = self.scene.object(self.support)
        top = data.xpos[self._support_body][2] + support.top_z_offset
        goal[2] = top + s.head_low_m - float(np.min((self.bowl_corners - self.bowl_centre) @ R_goal[2]))
        return goal - R_hand @ off_bowl, yaw_push

    def _edge_in_hand(self, data, p_cmd: np.ndarray, yaw_cmd: float, side: float) -> np.ndarray:
        """The base's bottom edge, mid-width, at the front (``side`` 1) or the back (-1), in the
        commanded hand's frame."""
        R_tool = data.xmat[self._cup_body].reshape(3, 3)
        edge = self.bowl_centre + np.array([0.0, side * self.front_depth,
                                            float(np.min(self.bowl_corners[:, 2])) - self.bowl_centre[2]])
        world = R_tool @ edge + data.xpos[self._cup_body]
        return quat_to_mat(hand_quat(yaw_cmd, *self.style.tilt)).T @ (world - p_cmd)

    def _to_rim(self, front_xy: np.ndarray) -> float:
        """How far along the direction the front edge travels to ``rim_stop_m`` short of the
        support's rim (its shape's ``rim_inner_radius`` about the support's axis)."""
        support = self.scene.object(self.support)
        centre = np.asarray(support.pos[:2], float)
        radius = float(support.shape["rim_inner_radius"]) - self.rim_stop_m
        d = self._direction()[:2]
        rel = np.asarray(front_xy, float) - centre
        b, c = float(rel @ d), float(rel @ rel) - radius ** 2  # |rel + d s| = radius
        return max(-b + math.sqrt(max(b * b - c, 0.0)), 0.0)

    def apply(self, t: float, data) -> None:
        """The plan, then the raise's tip back: over the raise's first half the hand turns about
        the across axis, pivoting on the base's back edge, so the front lifts the object off the
        support and it rolls to the back wall; the rise itself is the plan's."""
        super().apply(t, data)
        if self.phase not in ("raise", "present", "rest"):
            return
        if self._pivot is None:
            p, yaw = self._last_cmd
            self._pivot = self._edge_in_hand(data, p, yaw, -1.0)
        u = (t - self.t_start["raise"]) / max(self.style.durations["raise"], 1e-3)
        angle = -self._pitch_back * float(min_jerk(min(max(2.0 * u, 0.0), 1.0)))
        d = self._direction()
        R_p = axis_angle(np.array([-d[1], d[0], 0.0]), angle)  # positive: the front goes down
        turn_mocap_about(data, self._mocap, self._pivot, R_p)
