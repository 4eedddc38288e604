"""Frame-to-model tracking: register every frame to an object model that grows in the body frame.

Chaining adjacent registrations (track.py, `reference: previous`) adds every step's error to the
pose: over a 60-step carry a ~2.5 mm step error walks the end point 20-40 mm off, and the
policy learns to place short. Here the object has a model, points in its own body frame,
started from the first usable cloud, and every frame t+1 is registered against that model put
where the object is predicted to be (constant velocity from the last step). The pose comes
from the model, not from the previous frame, so step errors don't add up: at any time the
pose error is what one registration against the model leaves.

After a frame passes the quality gate its points join the model (in the body frame), so the
model grows as new sides come into view, as KISS-ICP keeps a local map. The model is a voxel
map with at most `max_points_per_voxel` points per voxel, first come first kept (points never
move once in; this keeps it bounded and deterministic); a frame joins only when it fits the
model well (fitness >= model.min_fitness_to_grow), so hand pixels at the mask edge of one bad
frame don't become part of the object.

When the frame does not fit the model (a jump, the hand hid the object for a while), it is
re-localised: first against the model from the previous pose (no velocity), then by global
registration (FPFH + RANSAC) against the model, refined locally. If nothing passes the gate
the adjacent-frame step is kept as the best measurement, flagged, as track.py does.

The object frame is the body frame: origin at the first usable cloud's centroid, world axes at
that frame. A point on the object keeps its body coordinates through the episode.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.se3 import inverse
from pipeline.registration.config import TrajectoryParams
from pipeline.registration.registrars import Registrar, Registration, rigid
from pipeline.registration.gate import _global_then_refine, passes_gate, register_step


class VoxelModel:
    """Body-frame points in a voxel map, at most `per_voxel` points per voxel, insertion order kept."""

    def __init__(self, voxel_m: float, per_voxel: int) -> None:
        self.voxel, self.per_voxel = float(voxel_m), int(per_voxel)
        self._points: list[np.ndarray] = []
        self._counts: dict[tuple[int, int, int], int] = {}

    def add(self, body_points: np.ndarray) -> int:
        """Insert points (K, 3); returns how many were kept."""
        keys = np.floor(np.asarray(body_points) / self.voxel).astype(np.int64)
        keep = np.zeros(len(keys), dtype=bool)
        for i, k in enumerate(map(tuple, keys)):
            n = self._counts.get(k, 0)
            if n < self.per_voxel:
                self._counts[k] = n + 1
                keep[i] = True
        if keep.any():
            self._points.append(np.asarray(body_points, dtype=np.float64)[keep])
        return int(keep.sum())

    @property
    def points(self) -> np.ndarray:
        return np.concatenate(self._points) if self._points else np.zeros((0, 3))

    def __len__(self) -> int:
        return int(sum(len(p) for p in self._points))


def _transform(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    return points @ T[:3, :3].T + T[:3, 3]


def damped_point_to_plane(source: np.ndarray, target: np.ndarray, params: TrajectoryParams,
                          damping: float, init: np.ndarray | None = None) -> Registration:
    """Point-to-plane ICP (Gauss-Newton, robust kernel) with the rotation damped.

    A body that looks the same turned about an axis (a cup, a bottle) leaves that turn
    unobserved: its Gauss-Newton direction has ~no curvature, and plain ICP lets noise spin
    the body along it, which moves every off-axis point of the body frame. Damping the rotation
    by `damping` x the mean curvature of the rotation block (Levenberg on the rotation only)
    keeps unobserved turns at the prediction while observed ones converge over the iterations.
    The rotation is about the source's centroid."""
    from scipy.spatial import cKDTree

    from pipeline.geometry.se3 import so3_exp
    from pipeline.registration.registrars import _normals, _robust_weights, score

    normals = _normals(target, params.normal_radius_m, params.normal_max_nn)
    tree, k = cKDTree(target), params.kernel
    init = np.eye(4) if init is None else np.asarray(init, dtype=np.float64)
    c = source.mean(axis=0)
    R, t = init[:3, :3].copy(), init[:3, :3] @ c + init[:3, 3] - c  # init as a turn about c
    for _ in range(params.max_iterations):
        moved = (source - c) @ R.T + c + t
        d, idx = tree.query(moved, distance_upper_bound=params.max_correspondence_m)
        ok = np.isfinite(d)
        if ok.sum() < 6:
            break
        n, q = normals[idx[ok]], target[idx[ok]]
        p = moved[ok]
        r = np.einsum("ij,ij->i", p - q, n)
        w = _robust_weights(np.abs(r), k.kind, k.scale_m)
        J = np.concatenate([np.cross(p - (c + t), n), n], axis=1)
        H = (J * w[:, None]).T @ J
        H[:3, :3] += damping * np.trace(H[:3, :3]) / 3.0 * np.eye(3) + 1e-12 * np.eye(3)
        H[3:, 3:] += 1e-12 * np.eye(3)
        xi = -np.linalg.solve(H, (J * (w * r)[:, None]).sum(axis=0))
        R, t = so3_exp(xi[:3]) @ R, t + xi[3:]
        if np.linalg.norm(xi[3:]) < 1e-7 and np.linalg.norm(xi[:3]) < 1e-7:
            break
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, c + t - R @ c
    return score(source, target, T, params.max_correspondence_m, "damped_point_to_plane",
                 params.normal_radius_m)


def translation_icp(source: np.ndarray, target: np.ndarray, params: TrajectoryParams,
                    iterations: int = 30) -> Registration:
    """Point-to-plane ICP over translation only (rotation kept), with the robust kernel.

    For a body that looks the same turned about an axis (a cup, a bottle) full ICP may spin it
    freely, which moves every off-axis point of the body frame; when that spin fails the step
    gate, the translation alone is still well measured."""
    from scipy.spatial import cKDTree

    from pipeline.registration.registrars import _normals, _robust_weights, score

    normals = _normals(target, params.normal_radius_m, params.normal_max_nn)
    tree, t = cKDTree(target), np.zeros(3)
    k = params.kernel
    for _ in range(iterations):
        d, idx = tree.query(source + t, distance_upper_bound=params.max_correspondence_m)
        ok = np.isfinite(d)
        if ok.sum() < 3:
            break
        n = normals[idx[ok]]
        r = np.einsum("ij,ij->i", source[ok] + t - target[idx[ok]], n)
        w = _robust_weights(np.abs(r), k.kind, k.scale_m)
        A = (n * w[:, None]).T @ n + 1e-9 * np.eye(3)
        step = -np.linalg.solve(A, (n * (w * r)[:, None]).sum(axis=0))
        t = t + step
        if np.linalg.norm(step) < 1e-7:
            break
    T = np.eye(4)
    T[:3, 3] = t
    return score(source, target, T, params.max_correspondence_m, "translation_icp", params.normal_radius_m)


def locate(cloud: np.ndarray, model: VoxelModel, predicted: np.ndarray, previous: np.ndarray,
           registrar: Registrar, params: TrajectoryParams) -> tuple[np.ndarray | None, Registration, bool]:
    """(pose or None, best registration, re-localised) of one frame against the model.

    A maps the cloud onto the model at pose P (A c ~ P m), so the frame's pose is inv(A) P; A's
    fitness is the share of the observation the model explains. Tried in order: from the predicted pose, from the previous pose, by global registration."""
    best = None
    starts = [predicted] + ([] if np.allclose(previous, predicted) else [previous])
    damping = params.model.rotation_damping
    if damping > 0:  # the model's own solver; else the configured registrar
        def registrar(c, m, init):
            return damped_point_to_plane(c, m, params, damping, init)
    attempts = [(P, registrar) for P in starts]
    attempts += [(P, lambda c, m, _: translation_icp(c, m, params)) for P in starts]  # rotation kept
    for i, (P, solve) in enumerate(attempts):
        r = solve(cloud, _transform(P, model.points), np.eye(4))
        if passes_gate(r, cloud, params, check_motion=True):
            return rigid(inverse(r.T) @ P), r, i > 0
        best = r if best is None or r.fitness > best.fitness else best
    model_world = _transform(previous, model.points)
    r = _global_then_refine(cloud, model_world, registrar, params)
    if passes_gate(r, cloud, params, check_motion=False):
        return rigid(inverse(r.T) @ previous), r, True
    return None, (r if r.fitness > best.fitness else best), True


def track_to_model(clouds: list[np.ndarray], usable: list[bool], params: TrajectoryParams,
                   registrar: Registrar):
    """Per frame poses (T, 4, 4) and per-step records, tracked against a growing body model.

    Returns (poses, fitness, rmse, flagged, recovered, methods); steps before the first usable
    frame are filled by the caller."""
    m = params.model
    n = len(clouds)
    first = next(i for i, ok in enumerate(usable) if ok)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[first, :3, 3] = clouds[first].mean(axis=0)
    model = VoxelModel(m.voxel_m, m.max_points_per_voxel)
    model.add(_transform(inverse(poses[first]), clouds[first]))
    fitness, rmse = np.zeros(n - 1), np.full(n - 1, np.inf)
    flagged, recovered = np.zeros(n - 1, dtype=bool), np.zeros(n - 1, dtype=bool)
    methods = ["none"] * (n - 1)
    velocity = np.eye(4)  # world-frame motion of the last good step
    for t in range(first, n - 1):
        if not usable[t + 1]:
            poses[t + 1] = rigid(velocity @ poses[t])
            flagged[t], methods[t] = True, "carried"
            continue
        predicted = rigid(velocity @ poses[t]) if params.warm_start else poses[t]
        pose, r, relocated = locate(clouds[t + 1], model, predicted, poses[t], registrar, params)
        if pose is None and usable[t]:  # the model lost it: measure the step from frame t, flagged
            step, was_flagged, retry_ok = register_step(clouds[t], clouds[t + 1], velocity, registrar, params)
            pose, r, relocated = rigid(step.T @ poses[t]), step, True
            recovered[t] = (not was_flagged) or retry_ok
            methods[t] = f"{step.method}@previous"
        elif pose is None:
            pose, methods[t] = predicted, "carried"
        else:
            recovered[t] = relocated
            methods[t] = f"{r.method}@model" + ("+relocalised" if relocated else "")
        flagged[t] = relocated
        fitness[t], rmse[t] = r.fitness, r.inlier_rmse
        poses[t + 1] = pose
        # constant velocity of the origin only: a turn the shape doesn't show (a cup about its
        # axis) would otherwise be predicted again every frame and add up
        velocity = np.eye(4)
        if not relocated:
            velocity[:3, 3] = pose[:3, 3] - poses[t][:3, 3]
        if not relocated and r.fitness >= m.min_fitness_to_grow and len(model) < m.max_points:
            model.add(_transform(inverse(pose), clouds[t + 1]))
    return poses, fitness, rmse, flagged, recovered, methods
