"""Short simulated episodes shared by the sim tests (generated once per session, workers=1)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OCRA_QUIET", "1")

from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from sim.config import SimConfig  # noqa: E402

STACK_SEED = 11
SORT_SEED = 21


def yaw_pose(xyz, yaw: float = 0.0):
    """A 4x4 pose at `xyz`, turned by `yaw` (rad) about the world's z: how the judges' tests
    place an object on the table."""
    import numpy as np

    from pipeline.geometry.se3 import make_T, so3_exp

    return make_T(so3_exp([0.0, 0.0, yaw]), np.asarray(xyz, dtype=float))


def assert_trials_apart_from_demos(spec) -> None:
    """Neither split's trial seeds is one of the task's demonstration seeds."""
    from deploy.evaluation_params import EvaluateParams

    demos = set(range(spec.seed, spec.seed + spec.episodes))
    for split in ("val", "test"):
        assert not set(EvaluateParams().trial_seeds(spec.seed, spec.episodes, split)) & demos, split


def short_config(**kw) -> SimConfig:
    """3 s episodes: the demonstrator compresses its plan to fit, the task still completes."""
    return SimConfig(duration_s=kw.pop("duration_s", 3.0), **kw)


def tiny_config(**kw) -> SimConfig:
    """Small, short, one camera: for tests about bookkeeping rather than images."""
    from sim.config import CameraPose

    cams = {"cam0": CameraPose(pos=(-0.10, -0.52, 0.45), lookat=(-0.10, 0.03, 0.0), fovy_deg=55.0)}
    return SimConfig(duration_s=kw.pop("duration_s", 2.0), width=64, height=64, cameras=cams, **kw)


@dataclass(frozen=True)
class SimEpisodes:
    root: Path  # generate_task output: <root>/stack (1 episode), <root>/weight_sort (2 episodes)
    cfg: SimConfig
    tiny: tuple[Path, Path, Path]  # task dirs: tiny stack seed S, seed S again, seed S + 1


@pytest.fixture(scope="session")
def sim_episodes(tmp_path_factory) -> SimEpisodes:
    from sim.demos import generate_episode, generate_task

    cfg = short_config()
    root = tmp_path_factory.mktemp("simraw")
    generate_task("stack", 1, seed=STACK_SEED, out_root=root, cfg=cfg, workers=1)
    generate_task("weight_sort", 2, seed=SORT_SEED, out_root=root, cfg=cfg, workers=1)
    tiny = []
    for name, seed in (("a", STACK_SEED), ("b", STACK_SEED), ("c", STACK_SEED + 1)):
        task_dir = tmp_path_factory.mktemp(f"simtiny_{name}") / "stack"
        generate_episode("stack", 0, seed, task_dir, tiny_config())
        tiny.append(task_dir)
    return SimEpisodes(root, cfg, tuple(tiny))


def scripted_grasp(world, force: float = 6.0):
    """Scripted grasp at the true cup (tests may read truth; the runner may not): open, come down
    from 10 cm above, close with ``force`` and let the squeeze settle. Returns (robot, gripper, T)."""
    import numpy as np

    from deploy.hardware.sim import SimGripper, SimRobot

    robot, grip = SimRobot(world), SimGripper(world)
    cup = world.object_poses()[0][:3, 3]
    T = np.eye(4)
    T[:3, 3] = cup + [0, 0, 0.10]
    grip.set_position(0.1)
    robot.move_to(T, blocking=True)
    T[:3, 3] = cup
    robot.move_to(T, blocking=True)
    grip.set_force(force)
    for _ in range(8):
        world.advance(0.1)
    return robot, grip, T


def scripted_release(world, robot, grip, T) -> None:
    """Open the fingers, let go, and back 8 cm up from ``T``."""
    grip.set_position(0.1)
    for _ in range(5):
        world.advance(0.1)
    up = T.copy()
    up[2, 3] += 0.08
    robot.move_to(up, blocking=True)
    world.advance(0.3)
