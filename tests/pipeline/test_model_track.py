"""Frame-to-model tracking (trajectories.reference: model): no drift, a body-fixed frame,
re-localisation after a jump, symmetric bodies, the model's bounds."""

from __future__ import annotations

import numpy as np

from pipeline.geometry.se3 import make_T, so3_exp
from pipeline.registration.config import ObjectModelParams, TrajectoryParams
from pipeline.registration.metrics import drift_mm, step_errors
from pipeline.registration.model_track import VoxelModel, translation_icp
from pipeline.registration.track import track_clouds
from tests.pipeline.test_registration import moving_object, object_surface

CAMERA = np.array([0.0, -0.5, 0.5])


def seen_from_camera(points: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The half of the body that faces the camera, as one depth view sees it."""
    return points[(points - centre) @ (CAMERA - centre) > 0]


def carried(T: int, seed: int, body, n: int = 1500, noise: float = 0.001, turn=(0.0, 0.0, 0.6)):
    """A body carried along an arc with a slow turn, seen from one side, resampled and noisy
    every frame (each frame sees a slightly different part of it)."""
    rng = np.random.default_rng(seed)
    poses = []
    for t in range(T):
        s = t / (T - 1)
        pos = [0.1 - 0.2 * s, -0.1 + 0.2 * s, 0.05 + 0.08 * np.sin(np.pi * s)]
        poses.append(make_T(so3_exp(np.asarray(turn) * s), pos))
    poses = np.array(poses)
    clouds = []
    for P in poses:
        pts = body(n, rng) @ P[:3, :3].T + P[:3, 3] + rng.normal(0, noise, (n, 3))
        clouds.append(seen_from_camera(pts, P[:3, 3]))
    return clouds, poses


def cylinder_surface(n: int, rng: np.random.Generator, r: float = 0.035, h: float = 0.09) -> np.ndarray:
    """A closed can: the same seen turned about its axis, every other motion observable."""
    k = n // 4
    a, z = rng.uniform(0, 2 * np.pi, n - k), rng.uniform(-h / 2, h / 2, n - k)
    wall = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
    a, rr = rng.uniform(0, 2 * np.pi, k), r * np.sqrt(rng.uniform(0, 1, k))
    lid = np.stack([rr * np.cos(a), rr * np.sin(a), np.full(k, h / 2)], axis=1)
    return np.concatenate([wall, lid])


def test_model_reference_does_not_drift_where_chained_registration_does():
    clouds, poses = carried(60, seed=0, body=object_surface)
    chained = track_clouds(clouds, TrajectoryParams(reference="previous"))
    model = track_clouds(clouds, TrajectoryParams(reference="model"))
    assert drift_mm(model.relative, poses) < 1.5, drift_mm(model.relative, poses)
    assert drift_mm(model.relative, poses) < 0.5 * drift_mm(chained.relative, poses)
    assert all(m.endswith("@model") for m in model.methods)


def test_the_object_frame_is_fixed_in_the_body():
    clouds, poses = carried(40, seed=1, body=object_surface)
    traj = track_clouds(clouds, TrajectoryParams(reference="model"))
    # the handle's tip, a body point away from the origin, in the estimated body frame
    tip_true_body = np.array([0.07, 0.0, 0.045, 1.0])
    tip_est_body = np.linalg.inv(traj.poses[0]) @ poses[0] @ tip_true_body
    est = np.einsum("tij,j->ti", traj.poses, tip_est_body)[:, :3]
    true = np.einsum("tij,j->ti", poses, tip_true_body)[:, :3]
    assert np.linalg.norm(est - true, axis=1).max() < 0.002
    assert np.allclose(traj.poses[0][:3, 3], clouds[0].mean(axis=0))


def test_a_symmetric_body_keeps_its_origin_on_track():
    """A cup looks the same turned about its axis; the origin (the first view's centroid,
    off the axis) must still follow the body, not spin about the axis. (A turn about the axis
    itself can't be seen by any registration, so the body tilts instead.)"""
    clouds, poses = carried(50, seed=2, body=cylinder_surface, turn=(0.15, 0.0, 0.0))
    traj = track_clouds(clouds, TrajectoryParams(reference="model"))
    origin_body = np.linalg.inv(poses[0]) @ traj.poses[0][:, 3]
    true = np.einsum("tij,j->ti", poses, origin_body)[:, :3]
    assert np.linalg.norm(traj.poses[:, :3, 3] - true, axis=1).max() < 0.004


def test_a_jump_is_relocalised_against_the_model():
    clouds, poses = moving_object(6, seed=2, jump_at=3)
    traj = track_clouds(clouds, TrajectoryParams(reference="model"))
    assert traj.flagged[3] and traj.recovered[3] and "relocalised" in traj.methods[3]
    rot, trans = step_errors(traj.relative, poses)
    assert rot.max() < 0.5 and trans.max() < 1.0, (rot, trans)


def test_a_hidden_frame_is_carried_and_the_next_is_measured_against_the_model():
    clouds, poses = moving_object(6, seed=4)
    clouds[2] = clouds[2][:5]  # the hand hid the object
    traj = track_clouds(clouds, TrajectoryParams(reference="model"))
    assert traj.flagged[1] and traj.methods[1] == "carried"
    assert not traj.flagged[2] and traj.methods[2].endswith("@model")  # frame 3 needs no frame 2
    assert np.linalg.norm(traj.poses[3][:3, 3] - traj.poses[0][:3, 3] - (poses[3][:3, 3] - poses[0][:3, 3])) < 1e-3


def test_same_clouds_give_the_same_bytes():
    clouds, _ = carried(15, seed=3, body=object_surface)
    a = track_clouds(clouds, TrajectoryParams(reference="model"))
    b = track_clouds(clouds, TrajectoryParams(reference="model"))
    assert a.poses.tobytes() == b.poses.tobytes() and a.methods == b.methods


def test_voxel_model_keeps_the_first_points_per_voxel_and_is_bounded():
    m = VoxelModel(0.01, per_voxel=2)
    pts = np.array([[0.001, 0, 0], [0.002, 0, 0], [0.003, 0, 0], [0.02, 0, 0]])
    assert m.add(pts) == 3 and len(m) == 3
    assert np.allclose(m.points, pts[[0, 1, 3]])
    assert m.add(pts) == 1  # only the 0.02 voxel had room left
    assert m.add(pts) == 0
    clouds, _ = carried(30, seed=4, body=object_surface)
    small = TrajectoryParams(reference="model", model=ObjectModelParams(max_points=500))
    assert track_clouds(clouds, small).poses.shape == (30, 4, 4)


def test_translation_icp_measures_a_shift_without_turning():
    rng = np.random.default_rng(5)
    target = cylinder_surface(3000, rng)
    shift = np.array([0.004, -0.003, 0.002])
    r = translation_icp(target[:1500] - shift, target, TrajectoryParams())
    assert np.allclose(r.T[:3, :3], np.eye(3)) and np.linalg.norm(r.T[:3, 3] - shift) < 5e-4
    assert r.fitness > 0.95


def test_body_point_error_is_zero_on_truth_and_ends_at_the_drift():
    from pipeline.geometry.se3 import inverse
    from pipeline.registration.metrics import body_point_errors_mm

    _, poses = carried(10, seed=6, body=object_surface)
    true_rel = poses[1:] @ inverse(poses[:-1])
    assert np.allclose(body_point_errors_mm(true_rel, poses), 0.0, atol=1e-9)
    shifted = true_rel.copy()
    shifted[4, :3, 3] += [0.002, 0.0, 0.0]  # one step 2 mm off: every later frame keeps it
    err = body_point_errors_mm(shifted, poses)
    assert np.allclose(err[:5], 0.0, atol=1e-9) and np.allclose(err[5:], 2.0, atol=1e-6)
    assert np.isclose(err[-1], drift_mm(shifted, poses))
