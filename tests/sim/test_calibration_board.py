"""Calibration on simulated ChArUco boards: rendering truth, the issue's targets at 224x224,
views that are off being named, and `ocra calibrate` writing rig.json and its figures."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.calibration.board import BoardDetector
from pipeline.calibration.config import CalibrateParams
from pipeline.calibration.session import calibrate
from pipeline.calibration.solve import CalibrationError
from pipeline.formats import FormatError, read_rig

pytest.importorskip("mujoco")

from sim.calibration_board import BoardScene, render_board_set  # noqa: E402


@pytest.fixture(scope="module")
def board_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("calib") / "set"
    render_board_set(out, CalibrateParams().board, seed=0, views=12, handeye_views=8)
    return out


def test_rendered_corners_land_on_their_true_projection():
    spec = CalibrateParams().board
    scene = BoardScene(spec)
    try:
        rng = np.random.default_rng(3)
        T = scene.facing_pose(rng)
        scene.place(T)
        images, truth = scene.render(), scene.truth()
    finally:
        scene.close()
    detector = BoardDetector(spec)
    for cam, img in zip(truth.cameras, images):
        det = detector.detect(img)
        assert len(det) >= 12
        pts_world = det.board_points @ T[:3, :3].T + T[:3, 3]
        uv, _ = truth.cameras[cam].project(pts_world)
        err = np.linalg.norm(uv - det.image_points, axis=1)
        assert np.median(err) < 0.4 and err.max() < 1.5, (cam, err)


def test_calibration_meets_the_targets_at_224(board_set):
    truth = json.loads((board_set / "truth.json").read_text())
    params = CalibrateParams(table_origin_m=tuple(truth["table_origin_m"]))
    cal = calibrate(board_set, params)
    f = cal.figures
    assert f["focal_err_pct"] <= 0.5
    assert f["principal_point_err_px"] <= 1.0
    assert f["extrinsic_rot_err_deg"] <= 0.2 and f["extrinsic_trans_err_mm"] <= 2.0
    assert f["handeye_rot_err_deg"] <= 0.5 and f["handeye_trans_err_mm"] <= 3.0
    assert all(px < 0.5 for px in f["reprojection_px"].values())
    assert cal.problems == []
    # the world frame is the table board's: moving its stated origin moves every camera with it
    shifted = calibrate(board_set, CalibrateParams(table_origin_m=tuple(np.add(truth["table_origin_m"], [0.1, 0, 0]))))
    d = shifted.rig.cameras["cam0"].T_world_cam[:3, 3] - cal.rig.cameras["cam0"].T_world_cam[:3, 3]
    np.testing.assert_allclose(d, [0.1, 0, 0], atol=1e-6)


def test_a_wrong_robot_pose_is_named(board_set, tmp_path):
    bad = tmp_path / "set"
    shutil.copytree(board_set, bad)
    poses = json.loads((bad / "handeye" / "poses.json").read_text())
    poses["003"][0][3] += 0.03  # 3 cm off in x: a pose logged from the wrong moment
    (bad / "handeye" / "poses.json").write_text(json.dumps(poses))
    truth = json.loads((bad / "truth.json").read_text())
    cal = calibrate(bad, CalibrateParams(table_origin_m=tuple(truth["table_origin_m"])))
    named = [p for p in cal.problems if p.startswith("handeye/")]
    assert named and named[0].startswith("handeye/003") and "mm" in named[0], cal.problems


def test_bad_folders_name_what_is_missing(board_set, tmp_path):
    with pytest.raises(FormatError, match="views"):
        calibrate(tmp_path, CalibrateParams())
    few = tmp_path / "few"
    shutil.copytree(board_set / "table", few / "table")
    for v in ("000", "001"):
        shutil.copytree(board_set / "views" / v, few / "views" / v)
    with pytest.raises(CalibrationError, match="camera cam0: 2 view"):
        calibrate(few, CalibrateParams())


def test_cli_writes_rig_and_figures(board_set, tmp_path, monkeypatch):
    from ocra.cli import app

    task = tmp_path / "task"
    task.mkdir()
    # an existing rig's tactile pads survive recalibration
    (task / "rig.json").write_text(json.dumps({
        "schema": "ocra.rig/1",
        "cameras": {"cam0": {"width": 224, "height": 224, "K": [[200, 0, 111.5], [0, 200, 111.5], [0, 0, 1]],
                             "T_world_cam": np.eye(4).tolist()}},
        "tactile_pads": {"left": {"width": 320, "height": 240, "mm_per_px": 0.1}}}))
    truth = json.loads((board_set / "truth.json").read_text())
    params = tmp_path / "params.yaml"
    params.write_text(f"calibrate:\n  table_origin_m: {list(truth['table_origin_m'])}\n")
    monkeypatch.setenv("OCRA_PARAMS", str(params))
    out = tmp_path / "fig.json"
    res = CliRunner().invoke(app, ["calibrate", str(board_set), "--rig", str(task), "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert "cam1" in res.output and "hand-eye: residual" in res.output
    rig = read_rig(task)
    assert set(rig.cameras) == {"cam0", "cam1"} and "left" in rig.tactile_pads
    assert rig.T_world_robot_base is not None
    fig = json.loads(out.read_text())
    for key in ("reprojection_px", "focal_err_pct", "extrinsic_rot_err_deg", "extrinsic_trans_err_mm",
                "handeye_rot_err_deg", "handeye_trans_err_mm"):
        assert key in fig
    # without truth.json the truth keys are absent
    (board_set / "truth.json").rename(tmp_path / "truth.json")
    try:
        res = CliRunner().invoke(app, ["calibrate", str(board_set), "--rig", str(tmp_path / "r2"), "--json", str(out)])
    finally:
        (tmp_path / "truth.json").rename(board_set / "truth.json")
    assert res.exit_code == 0, res.output
    fig = json.loads(out.read_text())
    assert "reprojection_px" in fig and "handeye_residual_mm" in fig and "focal_err_pct" not in fig


def test_views_from_a_short_video_per_camera(board_set, tmp_path):
    """The same views as one mp4 per camera (frame k = view k), as a user films them."""
    from pipeline.calibration.session import _read_rgb
    from pipeline.video import write_video

    vid = tmp_path / "set"
    shutil.copytree(board_set / "table", vid / "table")
    (vid / "views").mkdir()
    views = sorted(p for p in (board_set / "views").iterdir())
    for cam in ("cam0", "cam1"):
        write_video(vid / "views" / f"{cam}.mp4", np.stack([_read_rgb(v / f"{cam}.png") for v in views]), fps=10)
    truth = json.loads((board_set / "truth.json").read_text())
    shutil.copy(board_set / "truth.json", vid / "truth.json")
    cal = calibrate(vid, CalibrateParams(table_origin_m=tuple(truth["table_origin_m"])))
    assert sorted(cal.view_px["cam0"]) == [f"{k:03d}" for k in range(len(views))]
    assert cal.figures["focal_err_pct"] <= 0.5 and cal.figures["principal_point_err_px"] <= 1.0
    assert cal.hand_eye is None and cal.rig.T_world_robot_base is None


def test_cli_sim_board_set_in_one_command(tmp_path, monkeypatch):
    from ocra.cli import app

    monkeypatch.chdir(tmp_path)  # no params.yaml: the calibrate section's defaults
    out = tmp_path / "fig.json"
    res = CliRunner().invoke(app, ["calibrate", str(tmp_path / "boards"), "--sim", "--seed", "1",
                                   "--rig", str(tmp_path / "rig.json"), "--json", str(out)])
    assert res.exit_code == 0, res.output
    fig = json.loads(out.read_text())
    assert fig["focal_err_pct"] <= 0.5 and fig["extrinsic_trans_err_mm"] <= 2.0 and fig["handeye_trans_err_mm"] <= 3.0
    assert read_rig(tmp_path).T_world_robot_base is not None
