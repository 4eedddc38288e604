"""Trajectory quality against the simulator's object poses (truth object_poses[:, 0]).

Per step, the estimated world-frame motion D_t is compared with the true one
T_{t+1} inv(T_t): the rotation error is the angle between them; the translation error is how
far apart they put the object's origin, |D_t p_t - p_{t+1}| with p_t the true origin at t.
(Comparing the translation columns of D directly would charge a rotation error once per
metre between the object and the arbitrary world origin.) End-point drift: the first true
origin carried through every estimated motion, against the last true origin.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.se3 import inverse, rotation_distance_deg, so3_log

# a step "moves" when the true object origin moves or turns at least this much; most frames of
# a pick-and-place are at rest, and medians over all steps would mostly measure rest
MOVING_MM, MOVING_DEG = 1.0, 0.5


def step_errors(relative: np.ndarray, truth_poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per step (rotation error deg, translation error mm) of (T-1, 4, 4) motions vs (T, 4, 4)."""
    true_rel = truth_poses[1:] @ inverse(truth_poses[:-1])
    rot = rotation_distance_deg(relative, true_rel)
    p = truth_poses[:-1, :3, 3]
    moved = np.einsum("tij,tj->ti", relative[:, :3, :3], p) + relative[:, :3, 3]
    trans = 1000.0 * np.linalg.norm(moved - truth_poses[1:, :3, 3], axis=1)
    return rot, trans


def moving_steps(truth_poses: np.ndarray) -> np.ndarray:
    """(T-1,) bool: steps in which the object really moves (see MOVING_MM, MOVING_DEG)."""
    true_rel = truth_poses[1:] @ inverse(truth_poses[:-1])
    shift = 1000.0 * np.linalg.norm(truth_poses[1:, :3, 3] - truth_poses[:-1, :3, 3], axis=1)
    return (shift >= MOVING_MM) | (rotation_distance_deg(true_rel, np.eye(4)) >= MOVING_DEG)


def off_axis_rotation_errors(relative: np.ndarray, truth_poses: np.ndarray,
                             axis_local=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Per step rotation error (deg) without its part about the object's symmetry axis.

    A plain cylinder (the simulated cup) looks the same turned about its axis, so no
    registration of its geometry can see that turn; this is the error that remains."""
    true_rel = truth_poses[1:] @ inverse(truth_poses[:-1])
    err = so3_log(relative[:, :3, :3] @ np.swapaxes(true_rel[:, :3, :3], 1, 2))  # world frame
    axis = truth_poses[1:, :3, :3] @ np.asarray(axis_local, dtype=np.float64)
    err -= np.sum(err * axis, axis=1, keepdims=True) * axis
    return np.degrees(np.linalg.norm(err, axis=1))


def drift_mm(relative: np.ndarray, truth_poses: np.ndarray) -> float:
    """Distance between the first true origin carried by all estimated motions and the last."""
    p = np.append(truth_poses[0, :3, 3], 1.0)
    for D in relative:
        p = D @ p
    return float(1000.0 * np.linalg.norm(p[:3] - truth_poses[-1, :3, 3]))


def body_point_errors_mm(relative: np.ndarray, truth_poses: np.ndarray) -> np.ndarray:
    """(T,) distance between a body point carried by the estimated motions and the same point
    in truth, per frame: the true origin at frame 0 (a point of the body) through every
    estimated motion up to t, against the true origin at t. The drift is its last value."""
    p = np.append(truth_poses[0, :3, 3], 1.0)
    out = [0.0]
    for D, G in zip(relative, truth_poses[1:]):
        p = D @ p
        out.append(float(1000.0 * np.linalg.norm(p[:3] - G[:3, 3])))
    return np.asarray(out)


def _median(x: np.ndarray) -> float | None:
    return float(np.median(x)) if len(x) else None


def trajectory_metrics(relative: np.ndarray, flagged: np.ndarray, truth_poses: np.ndarray | None,
                       recovered: np.ndarray | None = None, symmetry_axis=None) -> dict:
    """Per-episode figures; error keys are None without truth. `symmetry_axis` (object frame)
    adds the moving-step rotation error without its unobservable part about that axis."""
    m: dict = {
        "flagged_steps": int(np.sum(flagged)),
        "unrecovered_steps": int(np.sum(flagged & ~recovered)) if recovered is not None else None,
        "rot_err_deg_median": None, "rot_err_deg_p95": None,
        "trans_err_mm_median": None, "trans_err_mm_p95": None, "drift_mm": None,
        "moving_steps": None, "rot_err_deg_median_moving": None, "trans_err_mm_median_moving": None,
        "rot_err_deg_median_moving_off_axis": None,
    }
    if truth_poses is None:
        return m
    if len(truth_poses) != len(relative) + 1:
        raise ValueError(f"truth has {len(truth_poses)} poses for {len(relative)} steps")
    rot, trans = step_errors(relative, truth_poses)
    moving = moving_steps(truth_poses)
    m.update(rot_err_deg_median=float(np.median(rot)), rot_err_deg_p95=float(np.percentile(rot, 95)),
             trans_err_mm_median=float(np.median(trans)), trans_err_mm_p95=float(np.percentile(trans, 95)),
             drift_mm=drift_mm(relative, truth_poses), moving_steps=int(moving.sum()),
             rot_err_deg_median_moving=_median(rot[moving]),
             trans_err_mm_median_moving=_median(trans[moving]))
    if symmetry_axis is not None:
        off = off_axis_rotation_errors(relative, truth_poses, symmetry_axis)
        m["rot_err_deg_median_moving_off_axis"] = _median(off[moving])
    return m


def read_truth_symmetry_axis(episode) -> tuple[float, float, float] | None:
    """The manipulated object's symmetry axis (object frame) when truth says it is a cylinder."""
    if not episode.has_truth:
        return None
    from pipeline.store import open_zarr

    objects = open_zarr(episode.truth_path).attrs.get("objects") or []
    first = next((o for o in objects if o.get("label") == 1), objects[0] if objects else None)
    if first and (first.get("shape") or {}).get("type") == "cylinder":
        return (0.0, 0.0, 1.0)  # MuJoCo cylinders run along their local z
    return None


def read_truth_object_poses(episode) -> np.ndarray | None:
    """(T, 4, 4) T_world_object of the manipulated object (object 0), or None without truth."""
    if not episode.has_truth:
        return None
    from pipeline.store import open_zarr

    g = open_zarr(episode.truth_path)
    if "object_poses" not in g:
        return None
    return np.asarray(g["object_poses"][:, 0], dtype=np.float64)
