"""The simulated robot: its looks, force-controlled grasp, camera override, and the truth classifier."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import SimConfig
from deploy.hardware.sim import SimCamera, SimTactile
from sim.robot_env import RobotWorld, truth_success
from tests.sim.conftest import scripted_grasp, scripted_release

SEED = 100_000


@pytest.fixture(scope="module")
def cfg():
    return SimConfig(distractors=(2, 2))


def _carry(world, robot, T, to_xy, z):
    up = T.copy()
    up[2, 3] = z + 0.08
    robot.move_to(up, blocking=True)
    up[:2, 3] = to_xy
    robot.move_to(up, blocking=True)
    up[2, 3] = z
    robot.move_to(up, blocking=True)
    return up


def test_robot_gripper_differs_in_looks_not_in_pads(cfg):
    import mujoco

    from sim.demos import _build

    world = RobotWorld("stack", SEED, cfg)
    try:
        m = world.model
        names = [m.body(i).name for i in range(m.nbody)]
        assert not any(n.startswith("demo_") for n in names), "the demonstrator must not be in the robot scene"
        _, demo_model, _, _ = _build("stack", 0, 0, cfg, "demonstrator")
        for side in ("left", "right"):
            np.testing.assert_allclose(m.geom(f"robot_pad_{side}").size, demo_model.geom(f"demo_pad_{side}").size)
            np.testing.assert_allclose(m.geom(f"robot_pad_{side}").friction, demo_model.geom(f"demo_pad_{side}").friction)
        robot_rgb = m.mat_rgba[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_MATERIAL, "robot_metal")][:3]
        demo_rgb = demo_model.mat_rgba[mujoco.mj_name2id(demo_model, mujoco.mjtObj.mjOBJ_MATERIAL, "demo_metal")][:3]
        assert np.abs(robot_rgb - demo_rgb).max() > 0.2  # dark metal vs the grey tool
        assert "demo_skin" not in [m.material(i).name for i in range(m.nmat)]
    finally:
        world.close()


def test_force_controlled_grasp_holds_the_cup_and_adapters_give_sensor_data(cfg):
    world = RobotWorld("stack", SEED, cfg)
    try:
        robot, grip, T = scripted_grasp(world, 6.0)
        normal = world.pads.pad_forces(world.data)[0][:, 0]
        np.testing.assert_allclose(normal, 6.0, rtol=0.1)
        st = grip.get_state()
        assert st.object_detected and abs(st.force_n - 6.0) < 0.6 and 0.06 < st.opening_m < 0.07
        z0 = world.object_poses()[0][2, 3]
        T[2, 3] += 0.08
        robot.move_to(T, blocking=True)
        assert world.object_poses()[0][2, 3] - z0 > 0.07  # lifted with the gripper
        stamp, img = SimCamera(world, camera="cam1").read()
        assert img.shape == (cfg.height, cfg.width, 3) and img.dtype == np.uint8 and stamp == world.now
        _, tac = SimTactile(world, pad="left").read()
        assert tac.dtype == np.uint8 and tac.ndim == 2
        np.testing.assert_allclose(robot.get_state().T_base_tcp[:3, 3], T[:3, 3], atol=0.005)
    finally:
        world.close()


def test_camera_override_moves_one_camera(cfg):
    ov = {"camera": "cam1", "pos": (0.3, -0.5, 0.45), "lookat": (0.0, 0.03, 0.0), "fovy_deg": 50.0}
    world = RobotWorld("stack", SEED, cfg, camera_override=ov)
    try:
        rig = world.rig()
        np.testing.assert_allclose(rig.cameras["cam1"].T_world_cam[:3, 3], ov["pos"], atol=1e-6)
        np.testing.assert_allclose(rig.cameras["cam0"].T_world_cam[:3, 3], cfg.cameras["cam0"].pos, atol=1e-6)
    finally:
        world.close()
    with pytest.raises(ValueError, match="cam7"):
        RobotWorld("stack", SEED, cfg, camera_override={**ov, "camera": "cam7"})


def test_classifier_success_stall_and_safety_stop(cfg):
    world = RobotWorld("stack", SEED, cfg)
    try:
        assert truth_success(world, None, False)["reason"].startswith("stall")
        assert truth_success(world, "object_lost", False)["outcome"] == "process_failure"
        robot, grip, T = scripted_grasp(world)
        box = world.object_poses()[1]
        top = box[2, 3] + world.scene.objects[1].shape["half_extents"][2]
        T = _carry(world, robot, T, box[:2, 3], top + 0.035 + 0.004)
        scripted_release(world, robot, grip, T)
        v = truth_success(world, None, True)
        assert v["outcome"] == "success", v
    finally:
        world.close()


def test_classifier_wrong_tray_is_an_outcome_failure(cfg):
    world = RobotWorld("weight_sort", SEED + 1, cfg)  # odd seed: the weighted cup -> black tray
    try:
        assert world.scene.place_on == "black tray"
        robot, grip, T = scripted_grasp(world, 8.0)
        white = world.object_poses()[1]
        top = white[2, 3] + world.scene.objects[1].shape["half_extents"][2]
        T = _carry(world, robot, T, white[:2, 3], top + 0.035 + 0.004)
        scripted_release(world, robot, grip, T)
        v = truth_success(world, None, True)
        assert v["outcome"] == "outcome_failure" and "wrong target" in v["reason"], v
    finally:
        world.close()
