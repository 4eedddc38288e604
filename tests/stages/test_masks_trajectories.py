"""masks and trajectories stages on one tiny simulated Stack episode (truth depth).

classical masks must find the cup (IoU >= 0.9); with truth depth and truth masks the
trajectory must meet the issue's per-step targets (rotation median <= 1 deg, translation
median <= 2 mm, drift <= 1 cm). Marked slow: it renders an episode (~10 s).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def stack_task(tmp_path_factory) -> Path:
    from sim.config import SimConfig
    from sim.demos import generate_task

    root = tmp_path_factory.mktemp("raw")
    generate_task("stack", 1, 7, root, SimConfig(), workers=1)
    return root / "stack"


def test_classical_masks_stage(stack_task, tmp_path):
    from pipeline.masks.config import MaskParams
    from pipeline.store import read_manifest, read_zarr
    from stages import masks

    out = tmp_path / "masks"
    metrics = masks.run(stack_task, out, MaskParams(), workers=1)
    assert metrics["iou_manipulated"] >= 0.9, metrics
    assert metrics["iou_context"] is not None and metrics["lost_frames"] >= 0
    arrays, attrs = read_zarr(out / "000000.zarr")
    assert arrays["labels"].dtype == np.uint8 and arrays["labels"].shape[:2] == (2, 90)
    assert attrs["backend"] == "classical" and attrs["label_names"] == ["background", "red cup", "brown box"]
    assert set(attrs["lost_frames"]) == {"cam0", "cam1"}
    # a second run finds the artifact fresh and reuses its metrics
    mtime = (out / "000000.zarr" / "manifest.json").stat().st_mtime
    again = masks.run(stack_task, out, MaskParams(), workers=1)
    assert again["iou_manipulated"] == metrics["iou_manipulated"]
    assert (out / "000000.zarr" / "manifest.json").stat().st_mtime == mtime
    assert read_manifest(out / "000000.zarr")["stage"] == "masks"


def test_trajectories_with_truth_depth_and_masks(stack_task, tmp_path):
    from pipeline.clouds.config import CloudsParams
    from pipeline.depth.config import DepthParams
    from pipeline.masks.config import MaskParams
    from pipeline.registration.config import TrajectoryParams
    from pipeline.store import read_zarr
    from stages import clouds, depth, masks, trajectories

    depth.run(stack_task, tmp_path / "depth", DepthParams(backend="truth"), workers=1)
    masks.run(stack_task, tmp_path / "masks", MaskParams(backend="truth"), workers=1)
    clouds.run(stack_task, tmp_path / "clouds", CloudsParams(scene_rgb=False), workers=1,
               depth_dir=tmp_path / "depth", masks_dir=tmp_path / "masks")
    m = trajectories.run(stack_task, tmp_path / "traj", TrajectoryParams(), workers=1,
                         clouds_dir=tmp_path / "clouds")
    assert m["rot_err_deg_median"] <= 1.0 and m["trans_err_mm_median"] <= 2.0, m
    assert m["drift_mm_median"] <= 10.0, m
    assert m["method"] == "icp_point_to_plane" and isinstance(m["flagged_steps"], int)
    arrays, attrs = read_zarr(tmp_path / "traj" / "000000.zarr")
    assert arrays["relative"].shape == (89, 4, 4) and arrays["poses"].shape == (90, 4, 4)
    for k in ("fitness", "inlier_rmse", "flagged", "recovered"):
        assert arrays[k].shape == (89,)
    assert arrays["flagged"].dtype == bool
    assert np.allclose(arrays["poses"][1:], arrays["relative"] @ arrays["poses"][:-1], atol=1e-6)
    # a second run of the step on the same clouds: the same arrays, bit for bit
    trajectories.run(stack_task, tmp_path / "traj_again", TrajectoryParams(), workers=1, clouds_dir=tmp_path / "clouds")
    again, _ = read_zarr(tmp_path / "traj_again" / "000000.zarr")
    assert sorted(again) == sorted(arrays)
    for k in arrays:
        assert again[k].tobytes() == arrays[k].tobytes(), k


def test_trajectories_need_the_clouds(stack_task, tmp_path):
    from pipeline.registration.track import TrajectoryError
    from stages import trajectories

    with pytest.raises(TrajectoryError, match="run the clouds stage first"):
        trajectories.run(stack_task, tmp_path / "traj", None, workers=1, clouds_dir=tmp_path / "none")


def test_a_tasks_cameras_pick_the_views_its_clouds_come_from(stack_task, tmp_path):
    """tasks.<task>.cameras: clouds from cam0 alone hold only points cam0 sees, and their
    manifests hash the cameras; with every camera the manifest hashes the section alone, as
    it did before the option (so no other task's artifacts went stale)."""
    from pipeline import store
    from pipeline.clouds import frame_clouds
    from pipeline.clouds.config import CloudsParams
    from pipeline.depth.config import DepthParams
    from pipeline.formats import read_rig
    from pipeline.masks.config import MaskParams
    from stages import clouds, depth, masks

    depth.run(stack_task, tmp_path / "depth", DepthParams(backend="truth"), workers=1)
    masks.run(stack_task, tmp_path / "masks", MaskParams(backend="truth"), workers=1)
    params = CloudsParams(scene_rgb=False)
    dirs = {"depth_dir": tmp_path / "depth", "masks_dir": tmp_path / "masks"}
    both = clouds.run(stack_task, tmp_path / "both", params, workers=1, **dirs)
    one = clouds.run(stack_task, tmp_path / "one", params, workers=1, cameras=("cam0",), **dirs)
    a_both, attrs_both = store.read_zarr(tmp_path / "both" / "000000.zarr")
    a_one, attrs_one = store.read_zarr(tmp_path / "one" / "000000.zarr")
    assert attrs_both["cameras"] == ["cam0", "cam1"] and attrs_one["cameras"] == ["cam0"]
    assert store.read_manifest(tmp_path / "both" / "000000.zarr")["params_hash"] == store.hash_params(params)
    assert store.read_manifest(tmp_path / "one" / "000000.zarr")["params_hash"] != store.hash_params(params)
    # frame 0's clouds are cam0's depth and masks alone through frame_clouds, and differ from both views'
    rig = read_rig(stack_task)
    d, _ = store.read_zarr(tmp_path / "depth" / "000000.zarr", ["depth", "confidence"])
    m, _ = store.read_zarr(tmp_path / "masks" / "000000.zarr", ["labels"])
    fc = frame_clouds([d["depth"][0, 0]], [rig.cameras["cam0"]], params, labels=[m["labels"][0, 0]],
                      confidences=[d["confidence"][0, 0]], seed=params.seed)
    assert np.array_equal(a_one["object_cloud"][0], fc.object_cloud)
    assert not np.array_equal(a_both["object_cloud"][0], fc.object_cloud)
    assert one["completeness_mm"] is not None and both["completeness_mm"] is not None
    assert a_one["n_manipulated"].mean() <= a_both["n_manipulated"].mean()
    with pytest.raises(clouds.CloudsError, match=r"tasks.<task>.cameras: \['cam9'\] not in the rig .*rig.json"):
        clouds.run(stack_task, tmp_path / "bad", params, workers=1, cameras=("cam9",), **dirs)
