"""Registration on synthetic object clouds with known motion: accuracy, gate, global recovery."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.geometry.se3 import inverse, make_T, rotation_distance_deg, so3_exp
from pipeline.registration.config import TrajectoryParams
from pipeline.registration.metrics import drift_mm, step_errors, trajectory_metrics
from pipeline.registration.registrars import make_registrar, rigid, weighted_kabsch
from pipeline.registration.track import (TrajectoryError, manipulated_points, passes_gate,
                                         register_step, track_clouds)


def box_surface(n: int, rng: np.random.Generator, size=(0.08, 0.06, 0.10), centre=(0, 0, 0)) -> np.ndarray:
    """n points on the surface of a box."""
    s = np.asarray(size)
    face = rng.integers(0, 6, n)
    pts = rng.uniform(-0.5, 0.5, (n, 3)) * s
    axis = face // 2
    pts[np.arange(n), axis] = np.where(face % 2 == 0, 0.5, -0.5) * s[axis]
    return pts + centre


def object_surface(n: int, rng: np.random.Generator) -> np.ndarray:
    """A box with a handle-like block on one side: no symmetry, so every rotation is
    observable and global registration has a single answer."""
    k = n // 5
    return np.concatenate([box_surface(n - k, rng),
                           box_surface(k, rng, (0.03, 0.02, 0.05), (0.055, 0.0, 0.02))])


def moving_object(T: int, seed: int = 0, n: int = 3000, noise: float = 0.0005, jump_at: int | None = None):
    """Clouds of a box carried along a smooth path (resampled every frame, noisy), and the
    true poses. `jump_at`: one step of 60 degrees and 4 cm, as after a tracking gap."""
    rng = np.random.default_rng(seed)
    poses = [make_T(np.eye(3), [0.1, 0.05, 0.06])]
    for t in range(T - 1):
        if t == jump_at:
            D = make_T(so3_exp([0.0, 0.0, np.radians(60)]), [0.04, 0.0, 0.0])
        else:
            D = make_T(so3_exp(np.array([0.004, -0.003, 0.02]) + rng.normal(0, 0.003, 3)),
                       [0.004, 0.002, 0.003])
        c = poses[-1][:3, 3]  # rotate about the object centre, as a hand does
        poses.append(make_T(np.eye(3), c + D[:3, 3]) @ make_T(D[:3, :3], [0, 0, 0])
                     @ make_T(np.eye(3), -c) @ poses[-1])
    poses = np.array(poses)
    clouds = [object_surface(n, rng) @ P[:3, :3].T + P[:3, 3] + rng.normal(0, noise, (n, 3)) for P in poses]
    return clouds, poses


def test_two_runs_on_the_same_clouds_give_the_same_bits():
    """Open3D is held to one thread (its TBB reductions otherwise sum in a varying order and the
    poses moved by ~1e-12 mm between runs); the artifacts must be byte-identical."""
    import open3d as o3d

    clouds, _ = moving_object(8, n=6000)
    runs = [track_clouds(clouds, TrajectoryParams(method="icp_point_to_plane")) for _ in range(3)]
    assert o3d.utility.get_max_threads() == 1
    for other in runs[1:]:
        for name in ("relative", "poses", "fitness", "inlier_rmse"):
            assert getattr(other, name).tobytes() == getattr(runs[0], name).tobytes(), name


def test_normals_on_more_threads_give_the_same_bits():
    """A lone episode estimates normals on every core (registrars.normal_threads); each point's
    normal is its own neighbourhood's, so the trajectory must be the same bytes."""
    import open3d as o3d

    from pipeline.registration.registrars import normal_threads

    clouds, _ = moving_object(6, n=6000)
    one = track_clouds(clouds, TrajectoryParams(method="icp_point_to_plane", reference="model"))
    with normal_threads(2):
        two = track_clouds(clouds, TrajectoryParams(method="icp_point_to_plane", reference="model"))
    assert o3d.utility.get_max_threads() == 1  # the registrations' sums stay on one thread
    for name in ("relative", "poses", "fitness", "inlier_rmse"):
        assert getattr(two, name).tobytes() == getattr(one, name).tobytes(), name


def test_point_to_plane_recovers_known_motion():
    clouds, poses = moving_object(12)
    traj = track_clouds(clouds, TrajectoryParams(method="icp_point_to_plane", reference="previous"))
    rot, trans = step_errors(traj.relative, poses)
    assert rot.max() < 0.2 and trans.max() < 0.5, (rot.max(), trans.max())
    assert not traj.flagged.any()
    assert (traj.fitness > 0.9).all() and (traj.inlier_rmse < 0.003).all()  # ~ point spacing
    # cumulative poses: first frame at the first cloud's centroid with world axes
    assert np.allclose(traj.poses[0][:3, :3], np.eye(3))
    assert np.allclose(traj.poses[0][:3, 3], clouds[0].mean(axis=0))
    assert np.allclose(traj.poses[1:], traj.relative @ traj.poses[:-1], atol=1e-9)
    assert drift_mm(traj.relative, poses) < 1.0


@pytest.mark.parametrize("method", ["icp_point_to_point", "kiss_icp"])
def test_other_methods_track_too(method):
    clouds, poses = moving_object(8, seed=1)
    traj = track_clouds(clouds, TrajectoryParams(method=method, reference="previous"))
    rot, trans = step_errors(traj.relative, poses)
    assert np.median(rot) < 1.0 and np.median(trans) < 1.0, (method, rot, trans)


def test_large_jump_fails_the_gate_and_global_registration_recovers_it():
    clouds, poses = moving_object(6, seed=2, jump_at=3)
    params = TrajectoryParams(reference="previous")
    # the local registration alone, from the warm start, does not explain the jump
    local = make_registrar(params)(clouds[3], clouds[4], np.eye(4))
    assert not passes_gate(local, clouds[3], params)
    traj = track_clouds(clouds, params)
    assert traj.flagged.tolist() == [False, False, False, True, False]  # flagged, never hidden
    assert traj.recovered[3] and traj.methods[3].startswith("fpfh_ransac")
    rot, trans = step_errors(traj.relative, poses)
    assert rot[3] < 0.5 and trans[3] < 1.0, (rot, trans)
    m = trajectory_metrics(traj.relative, traj.flagged, poses, traj.recovered)
    assert m["flagged_steps"] == 1 and m["unrecovered_steps"] == 0


def test_unrecoverable_step_stays_flagged():
    rng = np.random.default_rng(3)
    a = object_surface(2000, rng)
    b = rng.uniform(-0.3, 0.3, (2000, 3))  # not the same object at all
    params = TrajectoryParams()
    r, flagged, recovered = register_step(a, b, np.eye(4), make_registrar(params), params)
    assert flagged and not recovered


def test_frames_without_points_are_carried_and_flagged():
    clouds, poses = moving_object(6, seed=4)
    clouds[2] = clouds[2][:5]  # the hand hid the object
    traj = track_clouds(clouds, TrajectoryParams(reference="previous"))
    assert traj.flagged[1] and traj.flagged[2] and traj.methods[1] == "carried"
    with pytest.raises(TrajectoryError, match="fewer than 30 points in every frame"):
        track_clouds([c[:5] for c in clouds], TrajectoryParams(), where="episode X")


def test_metrics_use_the_object_origin_not_the_world_origin():
    _, poses = moving_object(5, seed=5)
    true_rel = poses[1:] @ inverse(poses[:-1])
    rot, trans = step_errors(true_rel, poses)
    assert np.allclose(rot, 0, atol=1e-6) and np.allclose(trans, 0, atol=1e-9)
    # a 1 degree error about the object's own centre moves its origin by nothing
    spin = np.array([make_T(np.eye(3), P[:3, 3]) @ make_T(so3_exp([0, 0, np.radians(1)]), [0, 0, 0])
                     @ make_T(np.eye(3), -P[:3, 3]) for P in poses[1:]])
    rot, trans = step_errors(spin @ true_rel, poses)
    assert np.allclose(rot, 1.0, atol=1e-6) and np.allclose(trans, 0, atol=1e-6)
    assert trajectory_metrics(true_rel, np.zeros(4, bool), None)["rot_err_deg_median"] is None


def test_helpers():
    rng = np.random.default_rng(6)
    src = rng.normal(size=(50, 3))
    T = make_T(so3_exp([0.1, 0.2, -0.3]), [0.1, 0, 0.2])
    assert np.allclose(weighted_kabsch(src, src @ T[:3, :3].T + T[:3, 3], np.ones(50)), T)
    noisy = T.copy()
    noisy[:3, :3] *= 1.001
    assert abs(np.linalg.det(rigid(noisy)[:3, :3]) - 1) < 1e-12
    assert rotation_distance_deg(rigid(noisy), T) < 1e-6
    cloud = np.zeros((2, 4, 4), np.float32)
    cloud[:, :3, 3] = [1, 1, 2]  # labels: two manipulated rows, one context, then a repeat
    cloud[:, 3, 3] = 1
    assert [len(c) for c in manipulated_points(cloud, np.array([3, 4]))] == [2, 3]


def test_keyframe_reference_stops_drift_at_rest():
    rng = np.random.default_rng(7)
    pose = make_T(so3_exp([0.1, 0.0, 0.3]), [0.1, 0.0, 0.05])
    # an object at rest, seen anew every frame (resampled, noisy): the truth never moves
    clouds = [object_surface(800, rng) @ pose[:3, :3].T + pose[:3, 3] + rng.normal(0, 0.001, (800, 3))
              for _ in range(25)]
    poses = np.repeat(pose[None], 25, axis=0)
    adjacent = track_clouds(clouds, TrajectoryParams(reference="previous"))
    keyframe = track_clouds(clouds, TrajectoryParams(reference="keyframe"))
    assert all(m.endswith("@keyframe0") for m in keyframe.methods[1:])
    assert drift_mm(keyframe.relative, poses) < 0.5
    assert drift_mm(keyframe.relative, poses) < drift_mm(adjacent.relative, poses)
    # and while the object moves it still follows it
    clouds, poses = moving_object(10, seed=8)
    rot, trans = step_errors(track_clouds(clouds, TrajectoryParams(reference="keyframe")).relative, poses)
    assert rot.max() < 0.3 and trans.max() < 0.5
