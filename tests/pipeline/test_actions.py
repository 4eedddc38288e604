"""The action layout (pipeline/actions.py): encoding an episode, decoding a chunk, conventions."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.actions import (
    ACTION_DIM,
    ACTION_NAMES,
    FORCE,
    ROTATION,
    TRANSLATION,
    actions_from_poses,
    actions_to_poses,
    apply_world_delta,
    pose_to_state,
    state_to_pose,
    world_delta,
)
from pipeline.geometry.se3 import is_valid_T, make_T, matrix_to_rot6d, so3_exp


def Rz(deg: float) -> np.ndarray:
    return so3_exp([0.0, 0.0, np.radians(deg)])


def action(d, R, force) -> np.ndarray:
    return np.concatenate([d, matrix_to_rot6d(R), [force]])


def random_trajectory(rng, n: int) -> np.ndarray:
    """n poses a few mm and degrees apart, away from the world origin."""
    out, R, p = [], so3_exp(rng.normal(size=3)), rng.normal(size=3) * 0.2
    for _ in range(n):
        out.append(make_T(R, p))
        R, p = so3_exp(rng.normal(0, 0.1, 3)) @ R, p + rng.normal(0, 0.01, 3)
    return np.stack(out)


def test_layout_is_the_documented_vector():
    assert ACTION_DIM == len(ACTION_NAMES) == 10
    assert (TRANSLATION, ROTATION, FORCE) == (slice(0, 3), slice(3, 9), 9)
    assert ACTION_NAMES[FORCE] == "grip_force_n"


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_actions_reproduce_the_trajectory(mode):
    poses = random_trajectory(np.random.default_rng(0), 12)
    force = np.linspace(0, 5, len(poses))
    a = actions_from_poses(poses, force, mode)
    assert a.shape == (len(poses), 10) and a.dtype == np.float32
    targets, f = actions_to_poses(poses[0], a[:-1], mode)
    np.testing.assert_allclose(targets, poses[1:], atol=1e-5)  # float32 actions
    np.testing.assert_allclose(f, force[1:], atol=1e-5)
    last, _ = actions_to_poses(poses[-1], a[-1:], mode)
    np.testing.assert_allclose(last[0], poses[-1], atol=1e-5)  # the last frame holds still
    np.testing.assert_allclose(state_to_pose(pose_to_state(poses)), poses, atol=1e-9)


def test_relative_rotation_turns_about_the_object_not_the_world_origin():
    T = make_T(np.eye(3), [0.5, 0.2, 0.1])
    (target,), (f,) = actions_to_poses(T, action([0, 0, 0], Rz(90), 3.0))
    np.testing.assert_allclose(target[:3, 3], [0.5, 0.2, 0.1], atol=1e-12)
    np.testing.assert_allclose(target[:3, :3], Rz(90), atol=1e-12)
    assert f == 3.0


def test_relative_steps_chain_and_translate_in_world_axes():
    T0 = make_T(Rz(90), [0.1, 0.0, 0.0])  # object rotated: its x axis is world y
    step = action([0.01, 0.0, 0.0], np.eye(3), 1.0)
    targets, _ = actions_to_poses(T0, np.stack([step, step, step]))
    # world-frame deltas: x grows by 1 cm per step whatever the object's orientation
    np.testing.assert_allclose(targets[:, 0, 3], [0.11, 0.12, 0.13], atol=1e-12)
    np.testing.assert_allclose(targets[:, 1, 3], 0.0, atol=1e-12)


def test_world_delta_inverts_apply_world_delta():
    T0, T1 = random_trajectory(np.random.default_rng(3), 2)
    d, dR = world_delta(T0, T1)
    np.testing.assert_allclose(apply_world_delta(T0, d, dR), T1, atol=1e-12)


def test_raw_network_rotations_are_orthonormalised_and_bad_input_is_named():
    raw = np.array([[0.0, 0.0, 0.0, 1.3, 0.1, 0.0, 0.2, 0.9, 0.05, 2.0]])
    (target,), _ = actions_to_poses(np.eye(4), raw)
    assert is_valid_T(target)
    # non-finite actions pass through as non-finite targets: deploy's safety monitor stops on them
    bad, _ = actions_to_poses(np.eye(4), np.full((1, 10), np.nan))
    assert not np.isfinite(bad).all()
    with pytest.raises(ValueError, match="10 entries"):
        actions_to_poses(np.eye(4), np.zeros((1, 9)))
    with pytest.raises(ValueError, match="mode"):
        actions_to_poses(np.eye(4), raw, mode="sideways")
    with pytest.raises(ValueError, match="mode"):
        actions_from_poses(random_trajectory(np.random.default_rng(0), 3), np.zeros(3), mode="sideways")
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        actions_to_poses(np.eye(3), raw)
