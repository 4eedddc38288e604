"""End to end on one tiny simulated Stack episode (1 s, 20 frames): `perceive` writes every
artifact and metrics file, `ocra perceive` and `ocra show cloud` work from the command line."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def tiny_stack(tmp_path_factory):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim.config import SimConfig
    from sim.demos import generate_task

    root = tmp_path_factory.mktemp("sim")
    generate_task("stack", 1, 0, root, SimConfig(duration_s=1.0), workers=1)
    return root / "stack"


@pytest.fixture(scope="module")
def perceived(tiny_stack, tmp_path_factory):
    from stages.perceive import perceive

    out = tmp_path_factory.mktemp("out")
    return out, perceive(tiny_stack, out, workers=1, params_file=os.devnull)


def test_perceive_writes_every_artifact_and_metrics(tiny_stack, perceived):
    from pipeline.store import read_zarr

    out, results = perceived
    for stage in ("depth", "masks", "clouds", "trajectories"):
        assert (out / stage / "stack" / "000000.zarr").is_dir(), stage
        saved = json.loads((out / "metrics" / stage / "stack.json").read_text())
        assert saved["episodes"] == 1 and results["timings_s"][stage] > 0
    depth, attrs = read_zarr(out / "depth" / "stack" / "000000.zarr")
    assert depth["depth"].shape == (2, 20, 224, 224) and depth["depth"].dtype == np.float32
    assert attrs["backend"] == "stereo" and attrs["cameras"] == ["cam0", "cam1"]
    m = results["depth"]
    assert m["abs_rel"] < 0.03 and m["valid_fraction"] > 0.4 and m["scale_err_pct"] is None, m
    clouds, cattrs = read_zarr(out / "clouds" / "stack" / "000000.zarr")
    assert clouds["object_cloud"].shape == (20, 1024, 4) and clouds["scene_cloud"].shape == (20, 1024, 3)
    assert clouds["n_manipulated"].min() > 50 and cattrs["empty_frames"] == []
    assert results["clouds"]["chamfer_mm"] < 15.0, results["clouds"]
    assert results["masks"]["iou_manipulated"] > 0.8
    assert results["trajectories"]["trans_err_mm_median"] is not None
    q = json.loads((out / "metrics" / "quality" / "stack.json").read_text())  # truth-free, as for a recording
    assert q["object_depth_valid"]["cam0"] > 0.5 and q["object_seen"]["cam1"] == 1.0, q
    assert q["flagged_step_fraction"] == pytest.approx(results["trajectories"]["flagged_steps"] / 19)  # 20 frames
    md = (out / "reports" / "quality" / "stack.md").read_text()
    assert "| object_seen[cam1] | 1 | >= 0.9 | ✔ |" in md and ("✘" in md) == (not q["ok"])


def test_overrides_switch_backends_and_bad_keys_are_refused(tiny_stack, tmp_path):
    from stages.perceive import PerceptionError, perceive

    res = perceive(tiny_stack, tmp_path, overrides={"depth.backend": "truth", "masks.backend": "truth"},
                   workers=1, params_file=os.devnull)
    assert res["depth"]["backend"] == "truth" and res["depth"]["abs_rel"] == 0.0
    assert res["clouds"]["chamfer_mm"] < 3.0
    with pytest.raises(PerceptionError, match="sections depth, masks, clouds, trajectories"):
        perceive(tiny_stack, tmp_path, overrides={"dataset.n_obs_steps": 2})
    with pytest.raises(PerceptionError, match="not a raw task folder"):
        perceive(tmp_path / "nowhere", tmp_path)


def test_cli_perceive_and_show_cloud(tiny_stack, perceived, tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from ocra.cli import app
    from pipeline.clouds.io import read_ply

    monkeypatch.setenv("OCRA_PARAMS", os.devnull)  # defaults, whatever the checkout's params.yaml says
    runner = CliRunner()
    res = runner.invoke(app, ["perceive", str(tiny_stack), "--out", str(tmp_path / "cli"),
                              "--depth-backend", "sensor", "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "cli" / "metrics" / "depth" / "stack.json").read_text())["backend"] == "sensor"
    res = runner.invoke(app, ["perceive", str(tiny_stack), "--out", str(tmp_path / "bad"),
                              "--depth-backend", "lidar"])
    assert res.exit_code == 2 and "lidar" in res.output
    out, _ = perceived
    art = out / "clouds" / "stack" / "000000.zarr"
    res = runner.invoke(app, ["show", "cloud", str(art), "--frame", "5", "--out", str(tmp_path / "c5")])
    assert res.exit_code == 0, res.output
    ply = read_ply(tmp_path / "c5.ply")
    assert len(ply["x"]) > 50 and set(np.unique(ply["label"])) <= {1, 2}
    assert (tmp_path / "c5.png").read_bytes()[:4] == b"\x89PNG"
    # a raw episode folder: computed on the spot (no data/clouds/ in this working directory)
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, ["show", "cloud", str(tiny_stack / "episodes" / "000000"), "--frame", "3",
                              "--out", str(tmp_path / "raw3.png")])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "raw3.ply").is_file() and (tmp_path / "raw3.png").is_file()
    # rich wraps the error panel at the terminal width, and the path's length varies
    res = runner.invoke(app, ["show", "cloud", str(art), "--frame", "99"], env={"COLUMNS": "1000"})
    assert res.exit_code != 0 and "frames 0..19" in " ".join(res.output.split()), res.output


def test_an_episode_with_its_own_rig_is_perceived_through_it(tmp_path):
    """simulate.randomise.rig: each episode's rig.json, not the task's, places its clouds."""
    import zarr

    from pipeline.store import read_zarr
    from sim.config import RandomiseConfig, SimConfig
    from sim.demos import generate_task
    from stages.perceive import perceive

    generate_task("stack", 1, 5, tmp_path / "raw", SimConfig(duration_s=1.0, randomise=RandomiseConfig(rig=True)),
                  workers=1)
    task_dir = tmp_path / "raw" / "stack"
    ep = task_dir / "episodes" / "000000"
    truth = zarr.open_group(str(ep / "truth" / "truth.zarr"), mode="r")
    T_cup, shape = np.asarray(truth["object_poses"][0, 0]), truth.attrs["objects"][0]["shape"]

    def off_the_cup_mm(out):
        """Median distance of frame 0's manipulated points to the true cup's cylinder."""
        perceive(task_dir, out, overrides={"depth.backend": "truth", "masks.backend": "truth"}, workers=1,
                 params_file=os.devnull)
        c = read_zarr(out / "clouds" / "stack" / "000000.zarr")[0]["object_cloud"][0]
        local = (c[c[:, 3] == 1, :3] - T_cup[:3, 3]) @ T_cup[:3, :3]
        r, hh = shape["radius"], shape["half_height"]
        rho, az = np.hypot(local[:, 0], local[:, 1]), np.abs(local[:, 2])
        outside = np.hypot(np.maximum(rho - r, 0), np.maximum(az - hh, 0))
        d = np.where((rho <= r) & (az <= hh), np.minimum(r - rho, hh - az), outside)
        return 1000 * float(np.median(d))

    assert off_the_cup_mm(tmp_path / "own") < 3.0
    # the same pixels read through the task's nominal rig land elsewhere: the stages read the episode's
    (ep / "rig.json").unlink()
    assert off_the_cup_mm(tmp_path / "nominal") > 15.0
