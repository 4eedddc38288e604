"""depth.backend = fused: the sensor's depth wherever it has any, stereo's in its holes."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.depth import DepthParams, estimate_depth, read_frames
from pipeline.depth.config import FusedParams
from pipeline.depth.fused import fuse
from pipeline.depth.metrics import depth_metrics
from pipeline.formats import list_episodes
from pipeline.store import open_zarr, write_zarr
from tests.pipeline.test_depth import make_rig, write_scene_task


def _params(limit: float) -> DepthParams:
    return DepthParams(min_depth_m=0.4, max_depth_m=2.0, fused=FusedParams(max_disagreement_m=limit))


def test_fuse_keeps_the_sensor_fills_its_holes_and_drops_disagreement():
    sensor = np.array([[0.80, 0.0, 0.30, 0.90, 0.0]], np.float32)  # a return, a hole, too near, ..
    sensor_conf = (sensor > 0).astype(np.float32)
    stereo = np.array([[0.81, 0.70, 0.75, 0.60, 0.0]], np.float32)
    stereo_conf = np.array([[0.9, 0.7, 0.8, 1.0, 0.0]], np.float32)
    depth, conf, counts = fuse(sensor, sensor_conf, stereo, stereo_conf, _params(0.03))
    # the sensor's 0.80 stays (stereo is 1 cm off: within 3 cm); its hole and its out-of-range
    # return take stereo's depth and confidence; 0.90 against stereo's 0.60 is neither's
    assert depth[0].tolist() == pytest.approx([0.80, 0.70, 0.75, 0.0, 0.0])
    assert conf[0].tolist() == pytest.approx([1.0, 0.7, 0.8, 0.0, 0.0])
    assert counts == pytest.approx({"sensor_fraction": 0.2, "filled_fraction": 0.4, "dropped_fraction": 0.2})
    kept, _, counts = fuse(sensor, sensor_conf, stereo, stereo_conf, _params(limit=0.0))
    assert kept[0, 3] == pytest.approx(0.90) and counts["dropped_fraction"] == 0.0  # 0: the sensor wins


def test_fused_backend_fills_a_sensors_holes_with_stereo_on_a_task_folder(tmp_path):
    task_dir, _, truth = write_scene_task(tmp_path, make_rig(size=112), n_frames=2)
    ep = list_episodes(task_dir)[0]
    rig = make_rig(size=112)
    mm = np.asarray(open_zarr(ep.sensor_depth_path)["depth"][...])
    frames = read_frames(ep, rig, 2)
    matched = estimate_depth(DepthParams(backend="stereo", min_depth_m=0.4, max_depth_m=2.0), ep, rig, frames)
    mm[:, :, 40:80, 30:90] = 0  # a blob the sensor lost, over the box and the table
    # a flying pixel far behind the table, where stereo matched in every view and frame
    good = (np.abs(matched.depth - truth) < 0.005).all(axis=(0, 1))
    good[40:80, 30:90] = False
    fy, fx = np.argwhere(good)[0]
    mm[:, :, fy, fx] = 1800
    write_zarr(ep.sensor_depth_path, {"depth": mm}, attrs={"cameras": list(rig.cameras), "unit": "mm"})
    sensed = estimate_depth(DepthParams(backend="sensor", min_depth_m=0.4, max_depth_m=2.0), ep, rig, frames)
    fused = estimate_depth(DepthParams(backend="fused", min_depth_m=0.4, max_depth_m=2.0,
                                       fused=FusedParams(max_disagreement_m=0.03)), ep, rig, frames)
    hole = mm == 0
    m_sensor, m_fused = depth_metrics(sensed.depth, truth), depth_metrics(fused.depth, truth)
    assert m_fused["valid_fraction"] > m_sensor["valid_fraction"] + 0.1, (m_sensor, m_fused)
    # in the hole the depth is stereo's, within stereo's accuracy on this scene
    assert depth_metrics(fused.depth[hole], truth[hole])["median_abs_err_mm"] < 6.0
    # outside it the sensor's own depth with confidence 1, or none where stereo disagrees by
    # more than 3 cm: the flying pixel, and a few of stereo's misses at the box's edges
    out = ~hole
    same = fused.depth[out] == sensed.depth[out]
    assert np.all(same | (fused.depth[out] == 0)) and np.all(fused.confidence[out][fused.depth[out] > 0] == 1)
    assert np.all(fused.depth[:, :, fy, fx] == 0)
    assert 0 < fused.info["dropped_fraction"] < 0.03 and 0 < fused.info["filled_fraction"] < 0.3


def test_fused_params_are_checked_and_the_cross_check_is_off_by_default():
    assert DepthParams().fused.max_disagreement_m == 0.0
    with pytest.raises(ValueError, match="max_disagreement_m must be >= 0"):
        DepthParams(fused=FusedParams(max_disagreement_m=-0.01))
