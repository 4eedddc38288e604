"""Object motion -> gripper motion: grasp offset, the frame chain world -> robot base, and the
receding-horizon window. (The action layout itself: tests/pipeline/test_actions.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from deploy.control import (
    ObjectTarget,
    ObjectToGripper,
    execution_window,
    gripper_pose_in_base,
    measure_grasp_offset,
)
from pipeline.actions import apply_world_delta
from pipeline.geometry.se3 import make_T, so3_exp


def Rz(deg: float) -> np.ndarray:
    return so3_exp([0.0, 0.0, np.radians(deg)])


def Rx(deg: float) -> np.ndarray:
    return so3_exp([np.radians(deg), 0.0, 0.0])


def test_gripper_target_in_base_frame_by_hand():
    # Robot base 0.4 m along world y, turned 90 degrees about z.
    T_world_base = make_T(Rz(90), [0.0, 0.4, 0.0])
    T_world_object = make_T(np.eye(3), [0.1, 0.2, 0.05])
    # Gripper 10 cm above the object, pointing down (its z axis along world -z).
    T_object_gripper = make_T(Rx(180), [0.0, 0.0, 0.10])
    T = gripper_pose_in_base(T_world_object, T_object_gripper, T_world_base)
    # world (0.1, 0.2, 0.15) - base origin (0, 0.4, 0) = (0.1, -0.2, 0.15); in base axes
    # (R_wb = Rz(90) maps base x to world y): x_b = -0.2, y_b = -0.1.
    np.testing.assert_allclose(T[:3, 3], [-0.2, -0.1, 0.15], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], Rz(90).T @ Rx(180), atol=1e-12)


def test_grasp_offset_round_trip_and_rigid_carry():
    rng = np.random.default_rng(1)
    T_world_base = make_T(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    T_world_object = make_T(so3_exp(rng.normal(size=3)), rng.normal(size=3) * 0.3)
    T_base_tcp = make_T(so3_exp(rng.normal(size=3)), rng.normal(size=3) * 0.3)
    chain = ObjectToGripper(T_world_base)
    with pytest.raises(RuntimeError, match="record_grasp"):
        chain.gripper_targets([ObjectTarget(T_world_object, 1.0)])
    T_og = chain.record_grasp(T_world_object, T_base_tcp)
    np.testing.assert_allclose(T_og, measure_grasp_offset(T_world_object, T_base_tcp, T_world_base))
    # the object where it was at grasp -> the gripper where it was at grasp
    (same,) = chain.gripper_targets([ObjectTarget(T_world_object, 4.0)])
    np.testing.assert_allclose(same.T_base_tcp, T_base_tcp, atol=1e-12)
    assert same.grip_force_n == 4.0
    # moving the object 5 cm up in world moves the gripper 5 cm up in world too
    moved = apply_world_delta(T_world_object, [0.0, 0.0, 0.05], np.eye(3))
    (up,) = chain.gripper_targets([ObjectTarget(moved, 4.0)])
    world_before = T_world_base @ T_base_tcp
    world_after = T_world_base @ up.T_base_tcp
    np.testing.assert_allclose(world_after[:3, 3] - world_before[:3, 3], [0, 0, 0.05], atol=1e-12)
    np.testing.assert_allclose(world_after[:3, :3], world_before[:3, :3], atol=1e-12)
    np.testing.assert_allclose(chain.object_pose_from_tcp(up.T_base_tcp), moved, atol=1e-12)


def test_execution_window_follows_diffusion_policy():
    assert execution_window(n_obs_steps=2, execute_steps=8, horizon=16) == slice(1, 9)
    assert execution_window(n_obs_steps=1, execute_steps=4, horizon=4) == slice(0, 4)
    with pytest.raises(ValueError, match="horizon"):
        execution_window(n_obs_steps=2, execute_steps=16, horizon=16)
