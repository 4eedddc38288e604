"""Trajectory cleaning for learning: bad steps held, jitter smoothed, smooth motion kept."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.actions import apply_world_delta, world_delta
from pipeline.geometry.se3 import make_T, rotation_distance_deg, so3_exp
from pipeline.registration.smooth import clean_trajectory


def _lift(T=40):
    """A cup lifted 2 mm per step, turning 0.5 deg per step about z."""
    return np.stack([make_T(so3_exp([0, 0, np.radians(0.5 * i)]), [0.1, 0.0, 0.05 + 0.002 * i]) for i in range(T)])


def test_smooth_motion_is_kept():
    poses = _lift()
    out, replaced = clean_trajectory(poses)
    assert not replaced.any()
    np.testing.assert_allclose(out, poses, atol=1e-9)


def test_a_flipped_step_is_held_and_the_rest_keeps_its_shape():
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
    # after the held step the motion continues: 2 mm up and 0.5 deg per step
    np.testing.assert_allclose(np.diff(out[:, 2, 3]), [0.002] * 19 + [0.0] + [0.002] * 19, atol=1e-9)
    assert rotation_distance_deg(out[-1, :3, :3], out[0, :3, :3]) == pytest.approx(0.5 * 38, abs=1e-6)


def test_jitter_is_reduced_and_known_bad_steps_are_held():
    rng = np.random.default_rng(0)
    poses = _lift()
    noisy = np.stack([make_T(so3_exp([0, 0, rng.normal(0, np.radians(3))]) @ T[:3, :3], T[:3, 3]) for T in poses])
    out, _ = clean_trajectory(noisy, window=5)
    step = lambda P: rotation_distance_deg(P[1:, :3, :3], P[:-1, :3, :3])  # noqa: E731
    assert step(out).std() < 0.5 * step(noisy).std()
    bad = np.zeros(39, bool)
    bad[5] = True
    held, replaced = clean_trajectory(poses, bad, window=1)
    assert replaced[5] and held[6, 2, 3] == pytest.approx(held[5, 2, 3])
    with pytest.raises(ValueError, match="bad_steps"):
        clean_trajectory(poses, bad[:-1])
    with pytest.raises(ValueError, match="odd"):
        clean_trajectory(poses, window=4)
