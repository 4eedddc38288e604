"""Track the manipulated object through an episode by registering adjacent clouds.

Step t registers cloud t onto cloud t+1, warm-started with step t-1's motion (objects in hand
move smoothly, so the last motion is the best guess). A step passes the quality gate when its
fitness and inlier RMSE are good enough and its motion is plausible. A step that fails is
flagged and retried: from the identity (the warm start can overshoot when the hand stops),
then by global registration (FPFH + RANSAC) refined by the local registrar. The best
candidate is kept, but the flag stays, so a failure is never silently accepted; `recovered`
says whether a retry passed the gate.

With `reference: keyframe`, frame t+1 is registered against the last keyframe rather than
frame t while the keyframe still overlaps it well (fitness >= keyframe_min_fitness), which
stops errors from piling up while the object rests or keeps the same side in view; when the
keyframe no longer fits, the step falls back to the adjacent frame and t+1 becomes the keyframe.

Motions are world-frame deltas D_t = T_{t+1} inv(T_t): they do not depend on where the object
frame sits, so any object frame composes with them. The cumulative pose starts from a frame at
the first cloud's centroid with world axes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry.se3 import inverse, make_T
from pipeline.registration.config import TrajectoryParams
from pipeline.registration.gate import passes_gate, register_step
from pipeline.registration.model_track import track_to_model
from pipeline.registration.registrars import Registrar, Registration, make_registrar, rigid

__all__ = ["Trajectory", "TrajectoryError", "manipulated_points", "passes_gate", "register_step", "track_clouds"]

MANIPULATED_LABEL = 1


class TrajectoryError(ValueError):
    """No trajectory can be made; the message names the episode and what is missing."""


@dataclass
class Trajectory:
    relative: np.ndarray  # (T-1, 4, 4) world-frame motion from frame t to t+1
    poses: np.ndarray  # (T, 4, 4) T_world_object, object frame at the first centroid
    fitness: np.ndarray  # (T-1,)
    inlier_rmse: np.ndarray  # (T-1,) metres (inf: no inliers)
    flagged: np.ndarray  # (T-1,) bool: failed the quality gate on the first try
    recovered: np.ndarray  # (T-1,) bool: a flagged step whose retry passed the gate
    methods: list[str]  # per step, which registration produced the kept motion


def manipulated_points(object_cloud: np.ndarray, n_valid: np.ndarray | None = None) -> list[np.ndarray]:
    """Per frame, the label-1 points (K, 3) of a clouds artifact's `object_cloud` (T, N, 4)."""
    out = []
    for t, frame in enumerate(np.asarray(object_cloud)):
        if n_valid is not None:
            frame = frame[: int(n_valid[t])]
        keep = (np.rint(frame[:, 3]) == MANIPULATED_LABEL) & np.isfinite(frame[:, :3]).all(axis=1)
        out.append(frame[keep, :3].astype(np.float64))
    return out


def _via_keyframe(clouds, keyframe: int, t: int, moved: list[np.ndarray], init: np.ndarray,
                  registrar: Registrar, params: TrajectoryParams) -> Registration | None:
    """Step t -> t+1 measured against the keyframe instead of frame t, or None when the
    keyframe no longer overlaps well enough (the caller then registers frame t and makes
    t+1 the keyframe). At rest, or while the same side stays in view, every frame is compared
    with one reference, so errors do not pile up step after step."""
    to_t = moved[t] @ inverse(moved[keyframe])  # keyframe -> t, as tracked so far
    r = registrar(clouds[keyframe], clouds[t + 1], rigid(init @ to_t))
    if r.fitness < params.keyframe_min_fitness or not passes_gate(r, clouds[keyframe], params,
                                                                    check_motion=False):
        return None
    step = Registration(rigid(r.T @ inverse(to_t)), r.fitness, r.inlier_rmse,
                        f"{r.method}@keyframe{keyframe}")
    return step if passes_gate(step, clouds[t], params) else None


def track_clouds(clouds: list[np.ndarray], params: TrajectoryParams,
                 registrar: Registrar | None = None, where: str = "episode") -> Trajectory:
    """Register every adjacent pair of `clouds` (list of (K_t, 3) world points)."""
    registrar = registrar or make_registrar(params)
    n = len(clouds)
    if n < 2:
        raise TrajectoryError(f"{where}: a trajectory needs at least 2 frames, got {n}")
    min_pts = params.gate.min_points
    usable = [len(c) >= min_pts for c in clouds]
    if not any(usable):
        raise TrajectoryError(
            f"{where}: the manipulated object's cloud has fewer than {min_pts} points in every "
            "frame (check the masks and depth of this episode, or trajectories.gate.min_points)")
    if params.reference == "model":
        return _track_model(clouds, usable, params, registrar)
    relative = np.tile(np.eye(4), (n - 1, 1, 1))
    fitness = np.zeros(n - 1)
    rmse = np.full(n - 1, np.inf)
    flagged = np.zeros(n - 1, dtype=bool)
    recovered = np.zeros(n - 1, dtype=bool)
    methods = ["none"] * (n - 1)
    last = np.eye(4)
    moved = [np.eye(4)]  # world-frame motion from frame 0 to frame t
    keyframe = 0  # reference: keyframe — the frame later clouds are registered against
    for t in range(n - 1):
        if not (usable[t] and usable[t + 1]):
            # nothing to measure: carry the last motion forward, and say so
            relative[t], flagged[t], methods[t] = last, True, "carried"
            moved.append(rigid(last @ moved[t]))
            keyframe = t + 1
            continue
        init = last if params.warm_start else np.eye(4)
        r = None
        if params.reference == "keyframe" and keyframe != t:
            r = _via_keyframe(clouds, keyframe, t, moved, init, registrar, params)
            if r is None:
                keyframe = t + 1  # the old keyframe no longer explains the object
        if r is None:
            r, flagged[t], recovered[t] = register_step(clouds[t], clouds[t + 1], init, registrar, params)
            if flagged[t] and not recovered[t]:
                keyframe = t + 1  # start over from a frame whose pose is at least consistent
        relative[t], fitness[t], rmse[t], methods[t] = r.T, r.fitness, r.inlier_rmse, r.method
        moved.append(rigid(r.T @ moved[t]))
        # a step that needed a retry (a jump, a stop) says nothing about the velocity
        last = r.T if not flagged[t] else np.eye(4)
    return _from_relative(clouds, usable, relative, fitness, rmse, flagged, recovered, methods)


def _track_model(clouds, usable, params, registrar) -> Trajectory:
    poses, fitness, rmse, flagged, recovered, methods = track_to_model(clouds, usable, params, registrar)
    first = next(i for i, ok in enumerate(usable) if ok)
    relative = np.stack([rigid(poses[t + 1] @ inverse(poses[t])) if t >= first else np.eye(4)
                         for t in range(len(poses) - 1)])
    return _from_relative(clouds, usable, relative, fitness, rmse, flagged, recovered, methods)


def _from_relative(clouds, usable, relative, fitness, rmse, flagged, recovered, methods) -> Trajectory:
    """Poses from the motions: the object frame at the first usable cloud's centroid."""
    n = len(clouds)
    first = next(i for i, ok in enumerate(usable) if ok)
    poses = np.empty((n, 4, 4))
    poses[first] = make_T(np.eye(3), clouds[first].mean(axis=0))
    for t in range(first, n - 1):  # forward from the first usable frame ...
        poses[t + 1] = relative[t] @ poses[t]
    for t in range(first - 1, -1, -1):  # ... and backward to the frames before it
        poses[t] = np.linalg.inv(relative[t]) @ poses[t + 1]
    return Trajectory(relative, poses, fitness, rmse, flagged, recovered, methods)
