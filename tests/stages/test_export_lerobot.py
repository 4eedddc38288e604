"""The export_lerobot stage and `ocra export lerobot` on a tiny synthetic task (explicit paths, no DVC)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from ocra_train.config import DatasetParams
from ocra_train.lerobot_export import ExportLeRobotParams, STATE_NAMES, episode_frames, open_dataset
from ocra_train.synthetic import write_synthetic_artifacts
from stages import dataset as dataset_stage
from stages import export_lerobot


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    dirs = write_synthetic_artifacts(root, "toy", episodes=3, n_frames=12)
    ds = root / "data" / "dataset" / "toy.zarr"
    dataset_stage.run("toy", dirs["raw"], dirs["clouds"], dirs["trajectories"], dirs["tactile_forces"], ds,
                      DatasetParams(image_size=32, n_points=64, n_scene_points=96), rotation="registered")
    out = root / "data" / "lerobot" / "toy"
    metrics = export_lerobot.run(dirs["raw"], ds, dirs["tactile_forces"], out, ExportLeRobotParams())
    return root, dirs, ds, out, metrics


def test_stage_metrics_and_features(task):
    root, dirs, ds, out, metrics = task
    assert (metrics["episodes"], metrics["frames"]) == (3, 36)
    assert metrics["bytes"] == sum(p.stat().st_size for p in out.rglob("*") if p.is_file()) > 0
    assert metrics["seconds"] > 0
    info = json.loads((out / "meta" / "info.json").read_text())
    feats = info["features"]
    assert feats["observation.state"]["shape"] == [10] and feats["observation.state"]["names"] == STATE_NAMES
    assert feats["observation.point_cloud"]["shape"] == [64, 4] and feats["action"]["shape"] == [10]
    assert feats["observation.tactile.pad0"]["shape"] == [3, 12, 16] and "observation.tactile.pad1" in feats
    assert feats["observation.images.cam0"]["dtype"] == "video"
    rows = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert rows[0]["tasks"] == ["toy: red cup (context: blue bin, green bin)"]


def test_frames_are_the_datasets(task):
    root, dirs, ds, out, _ = task
    view = open_dataset(ds, dirs["tactile_forces"])
    data = pq.read_table(out / "data/chunk-000/file-000.parquet").to_pydict()
    ep1 = episode_frames(view, 1, ExportLeRobotParams())
    sl = slice(12, 24)
    for key in ("observation.state", "action", "observation.point_cloud", "observation.tactile.pad1"):
        assert np.array_equal(np.asarray(data[key][sl], np.float32), ep1[key]), key
    # the state's last entry is the grip force at the frame; the action's is the next frame's
    assert np.allclose(ep1["observation.state"][1:, 9], ep1["action"][:-1, 9])


def test_cli_writes_the_export_and_names_a_missing_dataset(task, tmp_path):
    from ocra.cli import app

    root, dirs, *_ = task
    res = CliRunner().invoke(app, ["export", "lerobot", str(dirs["raw"]), "--out", str(tmp_path / "lr"),
                                   "--data", str(root / "data")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())["total_episodes"] == 3
    res = CliRunner().invoke(app, ["export", "lerobot", str(dirs["raw"]), "--out", str(tmp_path / "x"),
                                   "--data", str(tmp_path)])
    assert res.exit_code == 2 and "no dataset artifact" in res.output and not (tmp_path / "x").exists()
