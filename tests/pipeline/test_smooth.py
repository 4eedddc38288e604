"""Trajectory cleaning for learning: bad steps bridged, drift anchored, jitter smoothed, smooth motion kept."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.actions import apply_world_delta, world_delta
from pipeline.geometry.se3 import make_T, rotation_distance_deg, so3_exp
from pipeline.registration.smooth import anchor_to_centroids, clean_trajectory


def _lift(T=40):
    """A cup lifted 2 mm per step, turning 0.5 deg per step about z."""
    return np.stack([make_T(so3_exp([0, 0, np.radians(0.5 * i)]), [0.1, 0.0, 0.05 + 0.002 * i]) for i in range(T)])


def test_smooth_motion_is_kept():
    poses = _lift()
    out, replaced = clean_trajectory(poses)
    assert not replaced.any()
    np.testing.assert_allclose(out, poses, atol=1e-9)


def test_a_flipped_step_is_bridged_and_the_rest_keeps_its_shape():
    poses = _lift()
    # registration flips the cup by 80 deg in one step; the later steps are right again, so
    # the cumulative poses carry the flip from there on
    d, dR = world_delta(poses[:-1], poses[1:])
    dR[19] = so3_exp([np.radians(80), 0, 0]) @ dR[19]
    broken = [poses[0]]
    for i in range(39):
        broken.append(apply_world_delta(broken[-1], d[i], dR[i]))
    broken = np.stack(broken)
    out, replaced = clean_trajectory(broken, window=1)
    assert replaced.tolist() == [i == 19 for i in range(39)]
    # the bridged step moves like its neighbours (2 mm up) without turning; the rest keeps
    # its 2 mm and 0.5 deg per step
    np.testing.assert_allclose(np.diff(out[:, 2, 3]), [0.002] * 39, atol=1e-9)
    assert rotation_distance_deg(out[-1, :3, :3], out[0, :3, :3]) == pytest.approx(0.5 * 38, abs=1e-6)


def test_jitter_is_reduced_and_known_bad_steps_are_bridged():
    rng = np.random.default_rng(0)
    poses = _lift()
    noisy = np.stack([make_T(so3_exp([0, 0, rng.normal(0, np.radians(3))]) @ T[:3, :3], T[:3, 3]) for T in poses])
    out, _ = clean_trajectory(noisy, window=5)
    step = lambda P: rotation_distance_deg(P[1:, :3, :3], P[:-1, :3, :3])  # noqa: E731
    assert step(out).std() < 0.5 * step(noisy).std()
    bad = np.zeros(39, bool)
    bad[5] = True
    poses_bad = poses.copy()
    poses_bad[6:, 2, 3] += 0.03  # registration slipped 3 cm up at step 5 and kept the error
    bridged, replaced = clean_trajectory(poses_bad, bad, window=1)
    assert replaced[5] and bridged[6, 2, 3] - bridged[5, 2, 3] == pytest.approx(0.002)
    np.testing.assert_allclose(bridged[:, 2, 3], poses[:, 2, 3], atol=1e-9)
    with pytest.raises(ValueError, match="bad_steps"):
        clean_trajectory(poses, bad[:-1])
    with pytest.raises(ValueError, match="odd"):
        clean_trajectory(poses, window=4)


def test_drift_is_anchored_to_the_centroids_and_occlusion_shifts_are_low_passed():
    rng = np.random.default_rng(1)
    truth = _lift(60)
    # chained registration: each step 0.4 mm off sideways -> 24 mm of drift by the end
    drifted = truth.copy()
    drifted[:, 0, 3] += 0.0004 * np.arange(60)
    # the seen centroid: the truth plus 2 mm noise, a 10 mm shift while a hand covers the
    # object (frames 20-39) and some frames unseen
    centroids = truth[:, :3, 3] + rng.normal(0, 0.002, (60, 3))
    centroids[20:40, 1] += 0.010
    centroids[[3, 30, 31]] = np.nan
    out, _ = clean_trajectory(drifted, window=5, centroids=centroids, anchor_window=9)
    err = np.linalg.norm(out[:, :3, 3] - truth[:, :3, 3], axis=1)
    assert np.linalg.norm(drifted[-1, :3, 3] - truth[-1, :3, 3]) > 0.02
    assert err.max() < 0.013 and err[-10:].max() < 0.004, err.round(4)
    np.testing.assert_allclose(out[0], drifted[0])  # the object frame stays at the first pose
    # off: the drift stays; rotations are never touched by the anchor
    plain, _ = clean_trajectory(drifted, window=5, centroids=centroids, anchor_window=0)
    assert np.linalg.norm(plain[-1, :3, 3] - truth[-1, :3, 3]) > 0.02
    np.testing.assert_allclose(out[:, :3, :3], plain[:, :3, :3], atol=1e-9)
    with pytest.raises(ValueError, match="centroids"):
        anchor_to_centroids(drifted, centroids[:-1], 9)
