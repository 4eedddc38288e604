"""The quality gate and one registration step with its retries, shared by both trackers.

A step passes the gate when its fitness and inlier RMSE are good enough and its motion is
plausible; a step that fails is retried from the identity, then by global registration
(FPFH + RANSAC) refined by the local registrar (track.py's module docstring says more).
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.se3 import rotation_distance_deg
from pipeline.registration.config import TrajectoryParams
from pipeline.registration.registrars import Registrar, Registration, global_registration


def passes_gate(r: Registration, source: np.ndarray, params: TrajectoryParams,
                check_motion: bool = True) -> bool:
    """Fitness and inlier RMSE good enough; with `check_motion`, also a plausible motion for
    one frame (a local registration that moves this far has slid off, not followed). A
    global registration is judged by fitness and RMSE only: it is the one that may find a
    real jump, e.g. after the hand hid the object for a while."""
    g = params.gate
    ok = r.fitness >= g.min_fitness and r.inlier_rmse <= g.max_inlier_rmse_m
    if ok and check_motion:
        c = source.mean(axis=0)
        moved = np.linalg.norm(r.T[:3, :3] @ c + r.T[:3, 3] - c)  # how far the object centre moves
        turned = rotation_distance_deg(r.T, np.eye(4))
        ok = moved <= g.max_step_translation_m and turned <= g.max_step_rotation_deg
    return bool(ok)


def _better(a: Registration, b: Registration) -> Registration:
    """The more trustworthy of two failing candidates: more inliers, then tighter ones."""
    return a if (a.fitness, -a.inlier_rmse) >= (b.fitness, -b.inlier_rmse) else b


def register_step(source: np.ndarray, target: np.ndarray, init: np.ndarray,
                  registrar: Registrar, params: TrajectoryParams) -> tuple[Registration, bool, bool]:
    """(kept registration, flagged, recovered) for one step."""
    first = registrar(source, target, init)
    if passes_gate(first, source, params):
        return first, False, False
    best = first
    retries = []  # (attempt, whether it is local and so must also move plausibly)
    if not np.allclose(init, np.eye(4)):
        retries.append((lambda: registrar(source, target, np.eye(4)), True))
    retries.append((lambda: _global_then_refine(source, target, registrar, params), False))
    for retry, local in retries:
        r = retry()
        if passes_gate(r, source, params, check_motion=local):
            return r, True, True
        best = _better(best, r)
    return best, True, False


def _global_then_refine(source, target, registrar, params) -> Registration:
    coarse = global_registration(source, target, params.global_registration, params.max_correspondence_m)
    fine = registrar(source, target, coarse.T)
    fine.method = f"fpfh_ransac+{fine.method}"
    return fine
