"""Shared fixtures: a tiny synthetic raw task folder in the documented format (no simulator)."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("OCRA_QUIET", "1")
if "OCRA_FEATURE_CACHE" not in os.environ:  # the tests' trainings keep their ViT features out of the checkout
    os.environ["OCRA_FEATURE_CACHE"] = tempfile.mkdtemp(prefix="ocra-test-features-")
    atexit.register(shutil.rmtree, os.environ["OCRA_FEATURE_CACHE"], True)

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipeline.formats import EpisodeMeta, Prompts, Rig, episode_id, write_meta, write_rig  # noqa: E402
from pipeline.geometry.camera import PinholeCamera  # noqa: E402
from pipeline.video import write_video  # noqa: E402


def make_rig(width: int = 64, height: int = 48) -> Rig:
    cams = {}
    for i, name in enumerate(["cam0", "cam1"]):
        T = np.eye(4)
        T[0, 3] = -0.1 + 0.2 * i
        cams[name] = PinholeCamera.from_fovy(50.0, width, height, T_world_cam=T)
    return Rig(cameras=cams)


def write_synthetic_task(root: Path, task: str = "toy", episodes: int = 1, n_frames: int = 6) -> Path:
    """A moving red square on grey, two cameras: enough to exercise formats and validation."""
    task_dir = root / task
    rig = make_rig()
    write_rig(task_dir, rig)
    for e in range(episodes):
        ep_dir = task_dir / "episodes" / episode_id(e)
        meta = EpisodeMeta(task, 20.0, n_frames, Prompts("red cup", ("brown box",)), "real", seed=e)
        write_meta(ep_dir, meta)
        for cam in rig.cameras.values():
            frames = np.full((n_frames, cam.height, cam.width, 3), 120, np.uint8)
            for t in range(n_frames):
                frames[t, 10:20, 5 + 2 * t : 15 + 2 * t] = (200, 30, 30)
            name = [k for k, v in rig.cameras.items() if v is cam][0]
            write_video(ep_dir / f"{name}.mp4", frames, fps=20)
    return task_dir


@pytest.fixture
def toy_task(tmp_path: Path) -> Path:
    return write_synthetic_task(tmp_path)


@pytest.fixture(scope="session")
def ray_session():
    """One local Ray (2 CPUs, no dashboard) for every test that maps on the ray backend."""
    ray = pytest.importorskip("ray")
    from pipeline.executor import ExecutorParams, RayParams
    from pipeline.ray_executor import connect

    connect(ExecutorParams(backend="ray", ray=RayParams(num_cpus=2)))
    yield ray
    ray.shutdown()
