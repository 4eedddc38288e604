"""The truth judge on real MuJoCo world states: a scripted carry onto the box, then end states
constructed from it (the cup over the box's edge, tipped, still held, a context object moved), and
real drops (mid-carry, and released above the target)."""

from __future__ import annotations

import math
import sys

import mujoco
import numpy as np
import pytest

from sim.config import SimConfig
from sim.judge import Trial, judge_pick_place
from sim.robot_env import RobotWorld, truth_success
from sim.tasks import load_world
from tests.sim.conftest import scripted_grasp, scripted_release

SEED = 100_000


@pytest.fixture(scope="module")
def cfg():
    return SimConfig(distractors=(2, 2))


def _grasp_and_lift(world: RobotWorld, lift_m: float = 0.12):
    robot, grip, T = scripted_grasp(world, 6.0)
    T[2, 3] += lift_m
    robot.move_to(T, blocking=True)
    return robot, grip, T


def _box_top(world: RobotWorld) -> tuple[np.ndarray, float]:
    box = world.object_poses()[1]
    return box[:3, 3], float(box[2, 3] + world.scene.objects[1].shape["half_extents"][2])


def _set_pose(world: RobotWorld, body: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
    """Place a free body (a constructed end state; no physics step)."""
    adr = world.model.jnt_qposadr[world.model.body(body).jntadr[0]]
    world.data.qpos[adr:adr + 3] = pos
    world.data.qpos[adr + 3:adr + 7] = quat
    world.data.qvel[:] = 0.0
    mujoco.mj_forward(world.model, world.data)


@pytest.fixture(scope="module")
def placed(cfg):
    """The cup carried onto the box and released there (a success); yields (world, qpos)."""
    world = RobotWorld("stack", SEED, cfg)
    robot, grip, T = _grasp_and_lift(world)
    centre, top = _box_top(world)
    T[:2, 3] = centre[:2]
    robot.move_to(T, blocking=True)
    T[2, 3] = top + 0.035 + 0.004
    robot.move_to(T, blocking=True)
    held = truth_success(world, None, True, released=False)
    scripted_release(world, robot, grip, T)
    yield world, world.data.qpos.copy(), held
    world.close()


def _restore(world, qpos):
    world.data.qpos[:] = qpos
    world.data.qvel[:] = 0.0
    mujoco.mj_forward(world.model, world.data)


def test_released_on_the_box_is_a_success_and_unreleased_is_not(placed):
    world, qpos, held = placed
    _restore(world, qpos)
    v = truth_success(world, None, True)
    assert v["outcome"] == "success" and v["carried"] and v["released"], v
    # the same place without the release: the runner never opened the gripper on it
    assert truth_success(world, None, True, released=False)["outcome"] == "process_failure"
    # before the release (pads still on the cup, placed): not a success either way
    assert held["outcome"] == "process_failure" and "never released" in held["reason"], held
    assert held["still_held"] and held["placed"]["inside"]
    # released=None: the loop's completion stands for the release
    assert truth_success(world, None, False)["outcome"] == "process_failure"


def test_on_the_box_edge_or_tipped_is_an_outcome_failure_not_a_drop(placed):
    world, qpos, _ = placed
    box = world.object_poses()[1]
    hx = world.scene.objects[1].shape["half_extents"][0]
    _, top = _box_top(world)
    hh = world.scene.manipulated.shape["half_height"]
    try:
        edge = box[:3, 3] + box[:3, 0] * (hx + 0.012)  # centre past the edge, bottom on the top
        _set_pose(world, "cup", [edge[0], edge[1], top + hh])
        v = truth_success(world, None, True)
        assert v["outcome"] == "outcome_failure" and "off the brown box" in v["reason"], v
        on_side = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)  # 90 deg about x
        _set_pose(world, "cup", [box[0, 3], box[1, 3], top + world.scene.manipulated.shape["radius"]], on_side)
        v = truth_success(world, None, True)
        assert v["outcome"] == "outcome_failure" and "tipped" in v["reason"] and "on the brown box" in v["reason"], v
    finally:
        _restore(world, qpos)


def test_a_moved_context_object_is_a_collision_unless_the_world_moves_it(placed, tmp_path_factory):
    world, qpos, _ = placed
    try:
        for body in ("box", "cup"):  # push the box 5 cm, the cup on it
            adr = world.model.jnt_qposadr[world.model.body(body).jntadr[0]]
            world.data.qpos[adr] += 0.05
        mujoco.mj_forward(world.model, world.data)
        v = truth_success(world, None, True)
        assert v["outcome"] == "process_failure" and v["reason"].startswith("collision"), v
        # a world that declares the box movable (written here, found by its dotted path)
        pkg = tmp_path_factory.mktemp("worlds") / "judge_worlds"
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
        (pkg / "movable_box.py").write_text(
            '"""Stack, but the task may push the box."""\n'
            "from sim.tasks.stack import DURATION_S, PROMPTS, demonstrator, judge, scene  # noqa: F401\n"
            'MOVABLE_CONTEXT = ("brown box",)\n')
        sys.path.insert(0, str(pkg.parent))
        try:
            movable = load_world("judge_worlds.movable_box")
        finally:
            sys.path.remove(str(pkg.parent))
        assert movable.movable_context == ("brown box",)
        _, pad_obj = world.pads.world_forces(world.data)
        trial = Trial(world.scene, world.object_poses(), world.log, None, True, True, bool(np.any(pad_obj == 0)),
                      movable.movable_context)
        v = movable.judge(trial)
        assert v["outcome"] == "success" and v["context_moved_m"] == 0.0, v
        assert judge_pick_place(trial)["outcome"] == "success"
    finally:
        _restore(world, qpos)


def test_dropped_mid_carry_is_a_process_failure(cfg):
    world = RobotWorld("stack", SEED, cfg)
    try:
        robot, grip, T = _grasp_and_lift(world)
        centre, _ = _box_top(world)
        cup = world.object_poses()[0][:3, 3]
        T[:2, 3] = cup[:2] + 0.3 * (centre[:2] - cup[:2])  # a third of the way, over the table
        robot.move_to(T, blocking=True)
        grip.set_position(0.1)  # the fingers open mid-carry
        for _ in range(10):
            world.advance(0.1)
        v = truth_success(world, None, True, released=True)
        assert v["outcome"] == "process_failure" and v["reason"].startswith("drop"), v
        assert v["carried"] and v["fell_from_m"] > 0.04
    finally:
        world.close()


def test_released_above_the_target_is_judged_where_it_lands(cfg):
    world = RobotWorld("stack", SEED, cfg)
    try:
        robot, grip, T = _grasp_and_lift(world)
        centre, top = _box_top(world)
        T[:2, 3] = centre[:2]
        T[2, 3] = top + 0.035 + 0.05  # let go 5 cm above the box
        robot.move_to(T, blocking=True)
        scripted_release(world, robot, grip, T)
        v = truth_success(world, None, True)
        assert v["outcome"] in ("success", "outcome_failure") and "drop" not in v["reason"], v
        assert v["fell_from_m"] == 0.0
    finally:
        world.close()
