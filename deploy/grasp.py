"""The pre-grasp and grasp poses from perception: the task's GraspSpec applied to the perceived object.

    plan = plan_grasp(manipulated_points, spec.grasp)   # GraspPlan, world frame
    plan.T_world_object, plan.T_world_pregrasp, plan.T_world_grasp

The perceived object frame is the trajectories stage's: the first cloud's centroid, world axes.
The grasp point (``approach: top``) is the centre of the object's visible side (``centre: fit``,
a circle fit, deploy.perception_online.grasp_centre; ``centre: top``: the centroid of the points
within ``top_band_m`` of the top, an upright handle) at ``below_top_m`` under its perceived top, moved by
``offset_m`` in the object frame and kept ``min_height_m`` above the table; the gripper turns
``yaw_deg`` about the approach axis. The pre-grasp is ``pregrasp_m`` back along the approach.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deploy.perception_online import grasp_centre
from pipeline.tasks import GraspSpec


@dataclass(frozen=True)
class GraspPlan:
    T_world_object: np.ndarray  # (4, 4) the perceived object frame at the start
    T_world_pregrasp: np.ndarray  # (4, 4) TCP pose, open, before the final approach
    T_world_grasp: np.ndarray  # (4, 4) TCP pose where the fingers close


def plan_grasp(manipulated: np.ndarray, spec: GraspSpec) -> GraspPlan:
    """Pre-grasp and grasp TCP poses for the manipulated object's points (N, 3), world frame."""
    pts = np.asarray(manipulated, dtype=np.float64)[:, :3]
    if len(pts) == 0:
        raise ValueError("plan_grasp: the manipulated object's cloud is empty")
    T_object = np.eye(4)
    T_object[:3, 3] = pts.mean(axis=0)
    centre, top = grasp_centre(pts)
    if spec.centre == "top":  # an upright handle: a circle fit would take in the head below it
        centre = pts[pts[:, 2] >= top - spec.top_band_m, :2].mean(axis=0)
    point = np.array([centre[0], centre[1], top - spec.below_top_m]) + np.asarray(spec.offset_m, dtype=np.float64)
    point[2] = max(point[2], spec.min_height_m)
    T_grasp = np.eye(4)
    T_grasp[:3, :3] = _rot_z(math.radians(spec.yaw_deg))
    T_grasp[:3, 3] = point
    T_pre = T_grasp.copy()
    T_pre[:3, 3] -= spec.pregrasp_m * _APPROACH[spec.approach]
    return GraspPlan(T_object, T_pre, T_grasp)


# the direction the TCP moves along from the pre-grasp to the grasp, world frame
_APPROACH = {"top": np.array([0.0, 0.0, -1.0])}


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


NO_TURN_RAD = 1e-3  # below this a streamed motion keeps the goal's orientation throughout


def interpolate_pose(T_start: np.ndarray, T_goal: np.ndarray, t: float) -> np.ndarray:
    """The pose a fraction ``t`` in [0, 1] along the straight line (and the geodesic turn) from
    ``T_start`` to ``T_goal``; the goal's orientation throughout when the turn is negligible."""
    from pipeline.geometry.se3 import so3_exp, so3_log

    T = np.asarray(T_goal, dtype=np.float64).copy()
    T[:3, 3] = T_start[:3, 3] + (T_goal[:3, 3] - T_start[:3, 3]) * t
    omega = so3_log(T_goal[:3, :3] @ T_start[:3, :3].T)
    if float(np.linalg.norm(omega)) >= NO_TURN_RAD and t < 1.0:
        T[:3, :3] = so3_exp(omega * t) @ T_start[:3, :3]
    return T


def turn_angle(R0: np.ndarray, R1: np.ndarray) -> float:
    """The rotation angle (rad) from R0 to R1."""
    c = (float(np.trace(np.asarray(R0).T @ np.asarray(R1))) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))
