"""`ocra validate` on good and corrupted raw episodes: exit codes and messages that name the fault."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from pipeline.validate import validate
from pipeline.video import read_video, write_video


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ocra.cli", *args], capture_output=True, text=True)


def test_valid_task_and_single_episode(toy_task: Path):
    assert validate(toy_task).ok
    assert validate(toy_task / "episodes" / "000000").ok
    r = _cli("validate", str(toy_task))
    assert r.returncode == 0, r.stderr


def test_missing_rig(toy_task: Path):
    (toy_task / "rig.json").unlink()
    r = _cli("validate", str(toy_task))
    assert r.returncode == 2
    assert "rig.json" in r.stderr and "missing" in r.stderr


def test_K_not_3x3(toy_task: Path):
    rig = json.loads((toy_task / "rig.json").read_text())
    rig["cameras"]["cam1"]["K"] = rig["cameras"]["cam1"]["K"][:2]
    (toy_task / "rig.json").write_text(json.dumps(rig))
    report = validate(toy_task)
    assert not report.ok
    assert any("cameras.cam1.K" in p and "3x3" in p and "2x3" in p for p in report.problems)


def test_truncated_video(toy_task: Path):
    video = toy_task / "episodes" / "000000" / "cam1.mp4"
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 3])
    r = _cli("validate", str(toy_task))
    assert r.returncode == 2
    assert "cam1.mp4" in r.stderr


def test_dropped_frames_in_one_camera(toy_task: Path):
    video = toy_task / "episodes" / "000000" / "cam1.mp4"
    frames = read_video(video)
    write_video(video, frames[:-2], fps=20)
    report = validate(toy_task)
    assert any("cam1.mp4" in p and "4 frames" in p and "n_frames=6" in p and "cam0=6" in p for p in report.problems)


def test_missing_prompts(toy_task: Path):
    meta_path = toy_task / "episodes" / "000000" / "meta.json"
    meta = json.loads(meta_path.read_text())
    del meta["prompts"]["manipulated"]
    meta_path.write_text(json.dumps(meta))
    report = validate(toy_task)
    assert any("meta.json" in p and "manipulated" in p for p in report.problems)


def test_nan_in_truth_poses(toy_task: Path):
    from pipeline.store import write_zarr

    ep = toy_task / "episodes" / "000000"
    poses = np.tile(np.eye(4), (6, 1, 1, 1))
    poses[3, 0, 0, 3] = np.nan
    write_zarr(ep / "truth" / "truth.zarr", {"object_poses": poses}, attrs={"schema": "ocra.truth/1"})
    report = validate(toy_task)
    assert any("object_poses" in p and "frame 3" in p for p in report.problems)


def test_validation_never_writes(toy_task: Path, tmp_path: Path):
    before = {p: p.stat().st_mtime_ns for p in toy_task.rglob("*")}
    validate(toy_task)
    after = {p: p.stat().st_mtime_ns for p in toy_task.rglob("*")}
    assert before == after


def test_not_a_folder(tmp_path: Path):
    r = _cli("validate", str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such" in r.stderr
