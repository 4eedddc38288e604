"""Truth-free quality figures: what they count, and that an off figure names its episodes."""

import numpy as np
import pytest

from pipeline.geometry.camera import PinholeCamera
from pipeline.quality import QualityParams, cross_view_agreement, mask_depth_figures, registration_figures, report_markdown, task_quality


def _views(T=4, H=8, W=8, object_px=10, depth_px=5):
    labels = np.zeros((2, T, H, W), np.uint8)
    depth = np.zeros((2, T, H, W), np.float32)
    flat_l, flat_d = labels.reshape(2, T, -1), depth.reshape(2, T, -1)
    flat_l[:, :, :object_px] = 1
    flat_l[:, :, object_px:object_px + 6] = 2  # a context object, with depth: never counted
    flat_d[:, :, :depth_px] = 0.6
    flat_d[:, :, object_px:object_px + 6] = 0.7
    return depth, labels


def test_depth_on_the_object_counts_only_its_mask_pixels():
    depth, labels = _views(object_px=10, depth_px=5)
    depth[1, :, 0, 0] = np.nan  # NaN is no depth
    fig = mask_depth_figures(depth, labels, ["cam0", "cam1"], min_pixels=10)
    assert fig["object_depth_valid"] == pytest.approx({"cam0": 0.5, "cam1": 0.4})
    assert fig["object_seen"] == {"cam0": 1.0, "cam1": 1.0}
    labels[0, :2] = 0  # cam0 loses the object in half the frames
    fig = mask_depth_figures(depth, labels, ["cam0", "cam1"], min_pixels=10)
    assert fig["object_seen"]["cam0"] == 0.5 and fig["object_depth_valid"]["cam0"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="disagree"):
        mask_depth_figures(depth, labels[:, :3], ["cam0", "cam1"], 10)


def _square_seen_by(cam: PinholeCamera, half=0.04, z=0.6) -> tuple[np.ndarray, np.ndarray]:
    """A fronto-parallel patch |x|,|y| < half at depth z (world =
    cam0's frame), rendered into `cam` exactly: (depth, labels) images."""
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    ray = np.linalg.inv(cam.K) @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    R, t = cam.T_world_cam[:3, :3], cam.T_world_cam[:3, 3]
    d = R @ ray  # world-frame ray directions from the camera centre t
    s = (z - t[2]) / d[2]  # where each ray meets the plane z
    hit = t[:, None] + d * s
    inside = (np.abs(hit[0]) < half) & (np.abs(hit[1]) < half) & (s > 0)
    depth = np.where(inside, s * ray[2], 0.0).reshape(cam.height, cam.width)  # camera z = s * ray_z
    return depth.astype(np.float32), inside.reshape(cam.height, cam.width).astype(np.uint8)


def test_cross_view_agreement_sees_a_camera_that_moved_after_calibration():
    T1 = np.eye(4)
    T1[0, 3] = 0.2  # 20 cm baseline, parallel axes
    cams = {"cam0": PinholeCamera.from_fovy(55, 96, 96), "cam1": PinholeCamera.from_fovy(55, 96, 96, T_world_cam=T1)}
    views = [_square_seen_by(c) for c in cams.values()]
    depth = np.stack([v[0] for v in views])[:, None].repeat(3, axis=1)  # (camera, T=3, H, W)
    labels = np.stack([v[1] for v in views])[:, None].repeat(3, axis=1)
    assert labels.sum() > 0 and cross_view_agreement(depth, labels, cams) > 0.98
    bumped = T1.copy()
    bumped[0, 3] += 0.02  # the rig.json says cam1 is 2 cm from where it took the images
    off = cross_view_agreement(depth, labels, {"cam0": cams["cam0"], "cam1": PinholeCamera.from_fovy(55, 96, 96, T_world_cam=bumped)})
    assert off < 0.85
    assert cross_view_agreement(depth[:1], labels[:1], {"cam0": cams["cam0"]}) is None  # one view: no check


def test_registration_residual_skips_failed_steps():
    rmse = np.array([0.001, 0.002, 0.050, np.nan])
    flagged = np.array([False, False, True, False])
    fig = registration_figures(rmse, flagged, np.array([True, True, False, True]))
    assert fig["inlier_rmse_mm_median"] == pytest.approx(1.5)
    assert fig["flagged_step_fraction"] == 0.25 and fig["unrecovered_steps"] == 1


def test_an_episode_off_its_limit_is_named_with_what_to_look_at():
    good = {"object_depth_valid": {"cam0": 0.8, "cam1": 0.8}, "object_seen": {"cam0": 1.0, "cam1": 1.0},
            "inlier_rmse_mm_median": 0.8, "flagged_step_fraction": 0.0, "unrecovered_steps": 0}
    bad = {**good, "object_depth_valid": {"cam0": 0.8, "cam1": 0.1}, "flagged_step_fraction": 0.4,
           "unrecovered_steps": 3}
    figs = task_quality({"000000": good, "000001": bad, "000002": good}, QualityParams())
    by = {c["figure"]: c for c in figs["checks"]}
    assert figs["ok"] is False and figs["unrecovered_steps"] == 3
    assert by["object_depth_valid[cam1]"]["episodes_off"] == ["000001"]
    assert by["object_depth_valid[cam1]"]["value"] == pytest.approx(0.5667, abs=1e-4)  # still above 0.5 on average
    assert by["object_depth_valid[cam1]"]["ok"] is True
    assert by["flagged_step_fraction"]["ok"] is False and "gate" in by["flagged_step_fraction"]["hint"]
    assert by["object_depth_valid[cam0]"]["ok"] is True and by["object_depth_valid[cam0]"]["hint"] is None
    md = report_markdown("toy", figs)
    assert "| flagged_step_fraction | 0.133 | <= 0.1 | ✘ | 000001 |" in md and "What to look at" in md
    assert task_quality({"000000": good}, QualityParams())["ok"] is True


def test_limits_are_validated():
    with pytest.raises(ValueError, match="min_object_seen"):
        QualityParams(min_object_seen=1.5)
