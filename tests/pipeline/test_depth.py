"""Depth backends on a ray-cast scene whose depth is known exactly: a textured table and a box,
seen by a calibrated pair laid out like the simulator's (20 cm baseline, pitched down).

`render_scene` and `write_scene_task` are reused by test_clouds.py.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from pipeline.depth import DepthError, DepthParams, StereoParams, estimate_depth, read_frames
from pipeline.depth.backends import SensorDepth, TruthDepth
from pipeline.depth.base import clip_depth_range
from pipeline.depth.metrics import depth_metrics, scale_error_pct
from pipeline.depth.stereo import StereoDepth, StereoPair
from pipeline.formats import (TRUTH_SCHEMA, Episode, EpisodeMeta, Prompts, Rig, episode_id,
                              list_episodes, write_meta, write_rig)
from pipeline.geometry.camera import PinholeCamera, pixel_grid
from pipeline.store import write_zarr

BOX_HALF = np.array([0.04, 0.04, 0.05])


def look_at(pos, target) -> np.ndarray:
    """OpenCV camera-to-world pose looking from pos to target with no roll (z up world)."""
    pos, target = np.asarray(pos, float), np.asarray(target, float)
    z = (target - pos) / np.linalg.norm(target - pos)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = pos
    return T


def make_rig(size: int = 224, baseline: float = 0.2, layout: str = "horizontal") -> Rig:
    cams = {}
    centre = look_at((0.0, -0.52, 0.45), (0.0, 0.03, 0.0))
    for name, s in (("cam0", -0.5), ("cam1", 0.5)):
        if layout == "horizontal":
            T = look_at((s * baseline, -0.52, 0.45), (s * baseline, 0.03, 0.0))
        elif layout == "vertical":  # one camera above the other, along the image's y axis
            T = centre.copy()
            T[:3, 3] += s * baseline * centre[:3, 1]
        else:  # converging: both look at the workspace centre
            T = look_at((s * baseline, -0.52, 0.45), (0.0, 0.03, 0.0))
        cams[name] = PinholeCamera.from_fovy(50.0, size, size, T_world_cam=T)
    return Rig(cameras=cams)


def _texture(n: int = 512, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((n, n, 3), np.float32)
    for s in (2, 8, 32):
        img += cv2.resize(rng.random((n // s, n // s, 3)).astype(np.float32), (n, n),
                          interpolation=cv2.INTER_CUBIC) / 3
    return np.clip(img * 255, 0, 255).astype(np.uint8)


TEXTURE = _texture()


def render_scene(cam: PinholeCamera, box_centre, box_half=BOX_HALF):
    """RGB (H, W, 3) uint8, z-depth (H, W) metres (0 = nothing hit), label (H, W): 0 table,
    1 box. Textures are fixed to the surfaces, so stereo has something to match."""
    rays = cam.backproject(pixel_grid(cam.width, cam.height), np.ones((cam.height, cam.width)))
    R, c = cam.T_world_cam[:3, :3], cam.T_world_cam[:3, 3]
    d = rays @ R.T  # world direction scaled so that camera z = 1: ray parameter = z-depth
    lo, hi = np.asarray(box_centre) - box_half, np.asarray(box_centre) + box_half
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = np.where(d[..., 2] < 0, -c[2] / d[..., 2], np.inf)
        t1, t2 = (lo - c) / d, (hi - c) / d
        t_near, t_far = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
        t_box = np.where((t_far >= t_near) & (t_near > 0), t_near, np.inf)
    t = np.minimum(t_table, t_box)
    hit = np.isfinite(t)
    is_box = hit & (t_box <= t_table)
    p = c + d * np.where(hit, t, 0)[..., None]
    on_face = [np.isclose(p[..., i], lo[i], atol=1e-6) | np.isclose(p[..., i], hi[i], atol=1e-6) for i in range(3)]
    axis = np.argmax(np.stack(on_face, -1), -1)
    s = np.where(is_box, np.where(axis == 0, p[..., 1], p[..., 0]) - lo[0] + 1.3, p[..., 0])
    q = np.where(is_box, np.where(axis == 2, p[..., 1], p[..., 2]) - lo[2] + 1.7, p[..., 1])
    n = TEXTURE.shape[0]
    # one texture tile spans 0.9 m: no period near the 0.2 m baseline (or twice it), which
    # would let a swapped pair match as well as the right one
    rgb = cv2.remap(TEXTURE, (s / 0.9 % 1.0 * n).astype(np.float32), (q / 0.9 % 1.0 * n).astype(np.float32),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    rgb[~hit] = 0
    return rgb, np.where(hit, t, 0).astype(np.float32), is_box.astype(np.uint8)


def box_path(n_frames: int) -> np.ndarray:
    """Box centre per frame: slides along x and lifts a little."""
    s = np.linspace(0, 1, n_frames)
    return np.stack([-0.05 + 0.1 * s, 0.05 + 0 * s, BOX_HALF[2] + 0.03 * s], axis=1)


def write_scene_task(root, rig: Rig | None = None, n_frames: int = 3, task: str = "scene",
                     sensor_depth: bool = True):
    """A raw task folder in the documented format with truth (depth, segmentation, poses)."""
    from pipeline.video import write_video

    rig = rig or make_rig()
    task_dir = root / task
    write_rig(task_dir, rig)
    ep_dir = task_dir / "episodes" / episode_id(0)
    write_meta(ep_dir, EpisodeMeta(task=task, fps=10, n_frames=n_frames, source="sim", seed=0,
                                   prompts=Prompts("textured box", ())))
    centres = box_path(n_frames)
    rgb, depth, seg = {}, [], []
    for name, cam in rig.cameras.items():
        views = [render_scene(cam, c) for c in centres]
        rgb[name] = np.stack([v[0] for v in views])
        depth.append(np.stack([v[1] for v in views]))
        seg.append(np.stack([v[2] for v in views]))
        write_video(ep_dir / f"{name}.mp4", rgb[name], fps=10)
    poses = np.tile(np.eye(4), (n_frames, 1, 1, 1))
    poses[:, 0, :3, 3] = centres
    write_zarr(ep_dir / "truth" / "truth.zarr",
               {"depth": np.stack(depth), "segmentation": np.stack(seg), "object_poses": poses},
               attrs={"schema": TRUTH_SCHEMA, "cameras": list(rig.cameras)})
    if sensor_depth:
        mm = np.round(np.stack(depth) * 1000).astype(np.uint16)
        write_zarr(ep_dir / "depth.zarr", {"depth": mm}, attrs={"cameras": list(rig.cameras), "unit": "mm"})
    return task_dir, rgb, np.stack(depth)


def _stereo_params(**kw) -> DepthParams:
    return DepthParams(min_depth_m=0.4, max_depth_m=2.0, stereo=StereoParams(**kw))


@pytest.mark.parametrize("layout", ["horizontal", "vertical", "converging"])
def test_stereo_depth_matches_the_rendered_truth_in_both_views(layout):
    rig = make_rig(layout=layout)
    cams = list(rig.cameras.values())
    views = [render_scene(c, (0.0, 0.05, 0.05)) for c in cams]
    pair = StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params())
    assert pair.vertical == (layout == "vertical")
    for (z, conf), (_, truth, _) in zip(pair.depth(views[0][0], views[1][0]), views):
        m = depth_metrics(z, truth)
        # the outer strip of each view is not seen by the other camera: ~70 % can match
        assert m["valid_fraction"] > 0.55, m
        assert m["median_abs_err_mm"] < 3.0, m
        # converging views rectify with rotated, resampled images: more outliers far away
        assert m["abs_rel"] < (0.02 if layout == "converging" else 0.01), m
        assert np.all(conf[z > 0] > 0) and np.all(conf[z == 0] == 0)


def test_stereo_with_swapped_calibration_names_the_pair(tmp_path):
    rig = make_rig(size=112)
    cams = list(rig.cameras.values())
    views = [render_scene(c, (0.0, 0.05, 0.05)) for c in cams]
    frames = {"cam0": views[1][0][None], "cam1": views[0][0][None]}  # videos swapped
    ep = Episode(tmp_path, "000000")
    with pytest.raises(DepthError, match=r"stereo pair cam0/cam1: .*calibration"):
        StereoDepth(_stereo_params(min_valid_fraction=0.2))(ep, rig, frames)


def test_stage_backends_on_a_task_folder(tmp_path):
    task_dir, rgb, truth = write_scene_task(tmp_path, make_rig(size=112), n_frames=2)
    ep = list_episodes(task_dir)[0]
    rig = Rig(cameras=make_rig(size=112).cameras)
    frames = read_frames(ep, rig, 2)
    assert frames["cam0"].shape == (2, 112, 112, 3)
    for backend in ("truth", "sensor", "stereo"):
        res = estimate_depth(DepthParams(backend=backend, min_depth_m=0.4, max_depth_m=2.0), ep, rig, frames)
        assert res.depth.shape == truth.shape and res.depth.dtype == np.float32
        m = depth_metrics(res.depth, truth)
        limit = {"truth": 1e-3, "sensor": 0.6, "stereo": 6.0}[backend]
        assert m["median_abs_err_mm"] < limit, (backend, m)
    p = DepthParams(backend="truth")
    one = estimate_depth(p, ep, rig, {k: v[1:] for k, v in frames.items()}, frame_indices=[1])
    assert np.allclose(one.depth[:, 0], clip_depth_range(truth[:, 1], p))  # depth range applies


def test_bad_depth_is_named_by_episode_view_and_frame(tmp_path):
    task_dir, _, truth = write_scene_task(tmp_path, make_rig(size=64), n_frames=2, sensor_depth=False)
    ep = list_episodes(task_dir)[0]
    rig = make_rig(size=64)
    frames = read_frames(ep, rig, 2)
    with pytest.raises(DepthError, match=r"episode .*000000.*no depth.zarr|has no depth.zarr"):
        SensorDepth(DepthParams())(ep, rig, frames)
    bad = truth.copy()
    bad[1, 1, 5, 5] = np.nan
    write_zarr(ep.truth_path, {"depth": bad}, attrs={"schema": TRUTH_SCHEMA, "cameras": ["cam0", "cam1"]})
    with pytest.raises(DepthError, match=r"view cam1, frame 1: depth has NaN"):
        estimate_depth(DepthParams(backend="truth"), ep, rig, frames)
    black = {k: v.copy() for k, v in frames.items()}
    black["cam0"][1] = 0
    with pytest.raises(DepthError, match=r"view cam0, frame 1: no valid depth"):
        estimate_depth(_stereo_params(min_valid_fraction=0.0), ep, rig, black)


def test_truth_backend_refuses_recorded_episodes(tmp_path):
    with pytest.raises(DepthError, match="truth/"):
        TruthDepth(DepthParams())(Episode(tmp_path, "000000"), make_rig(), {})


def test_depth_metrics_and_scale_error():
    truth = np.full((2, 3, 4, 4), 1.0, np.float32)
    truth[0, 0, 0, 0] = 0  # invalid truth is not scored
    pred = truth * 1.02
    pred[1, 2] = 0  # one view-frame predicted nothing
    m = depth_metrics(pred, truth)
    assert m["abs_rel"] == pytest.approx(0.02, rel=1e-4)
    assert m["rmse_mm"] == pytest.approx(20.0, rel=1e-3)
    assert m["valid_fraction"] == pytest.approx((95 - 16) / 95)
    assert scale_error_pct(pred, truth) == pytest.approx(2.0, rel=1e-3)
    assert depth_metrics(pred, np.zeros_like(truth))["abs_rel"] is None


def test_depth_params_are_validated():
    from pipeline.config import ParamsError, from_dict

    p = from_dict(DepthParams, {"backend": "sensor", "stereo": {"block_size": 7}}, "depth")
    assert p.backend == "sensor" and p.stereo.block_size == 7
    with pytest.raises(ParamsError, match=r"depth.stereo: unknown key"):
        from_dict(DepthParams, {"stereo": {"blocksize": 7}}, "depth")
    with pytest.raises(ParamsError, match="odd"):
        from_dict(DepthParams, {"stereo": {"block_size": 4}}, "depth")
    with pytest.raises(ParamsError, match="not one of"):
        from_dict(DepthParams, {"backend": "lidar"}, "depth")


def test_depth_stage_writes_artifacts_and_metrics(tmp_path):
    from pipeline.store import read_manifest, read_zarr
    from stages import depth as depth_stage

    task_dir, _, truth = write_scene_task(tmp_path, make_rig(size=112), n_frames=2)
    out = tmp_path / "out" / "depth" / "scene"
    params = _stereo_params()
    metrics = depth_stage.run(task_dir, out, params, workers=1)
    arrays, attrs = read_zarr(out / "000000.zarr")
    assert arrays["depth"].shape == truth.shape and arrays["confidence"].shape == truth.shape
    assert attrs["backend"] == "stereo" and attrs["cameras"] == ["cam0", "cam1"]
    assert attrs["scale"] is None and attrs["flagged_frames"] == []
    assert metrics["rmse_mm"] is not None and metrics["valid_fraction"] > 0.5
    assert metrics["scale_err_pct"] is None  # stereo is metric: no scale to check
    # the manipulated object's own pixels (truth label 1) get their own figures
    assert 0 < metrics["object_valid_fraction"] <= 1 and metrics["object_median_abs_err_mm"] >= 0
    truth_metrics = depth_stage.run(task_dir, tmp_path / "truth_depth", DepthParams(backend="truth"), workers=1)
    assert truth_metrics["object_valid_fraction"] == 1.0 and truth_metrics["object_median_abs_err_mm"] < 0.1
    json.dumps(metrics)
    before = read_manifest(out / "000000.zarr")
    again = depth_stage.run(task_dir, out, params, workers=1)  # fresh: skipped, same metrics
    assert read_manifest(out / "000000.zarr") == before and again == metrics


# cam0 of the parallel pair, and cam1 turned in (the sim's `converging` preset, 40 cm apart)
# or the paper's novel view (56 cm apart, lower and 40 deg to the side, another lens)
CONVERGING_RIGS = {
    "turned_in": ((-0.10, -0.52, 0.45), (-0.10, 0.03, 0.0), 55.0, (0.30, -0.50, 0.45), (0.0, 0.03, 0.0), 50.0),
    "novel_view": ((-0.10, -0.52, 0.45), (-0.10, 0.03, 0.0), 55.0, (0.40, -0.32, 0.30), (0.10, 0.02, 0.02), 40.0),
}


def _converging_pair(name: str) -> list[PinholeCamera]:
    p0, l0, f0, p1, l1, f1 = CONVERGING_RIGS[name]
    poses = ((p0, l0, f0), (p1, l1, f1))
    return [PinholeCamera.from_fovy(f, 224, 224, T_world_cam=look_at(p, lk)) for p, lk, f in poses]


@pytest.mark.parametrize("rig", sorted(CONVERGING_RIGS))
def test_strongly_converging_pairs_are_framed_per_view_at_the_source_focal_length(rig):
    cams = _converging_pair(rig)
    views = [render_scene(c, (0.0, 0.05, 0.05)) for c in cams]
    pair = StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params())
    assert pair.framing == "per_view"
    baseline = np.linalg.norm(cams[0].T_world_cam[:3, 3] - cams[1].T_world_cam[:3, 3])
    # OpenCV's framing of these pairs: f x B of 17 px m (a disparity is 2 cm at 0.6 m) or a
    # rectified view with no source pixel; per view it keeps the narrower lens' focal length
    assert pair.fB == pytest.approx(min(c.fx for c in cams) * baseline, rel=1e-6)
    opencv = StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params(), framing="opencv")
    assert opencv.fB < 0.25 * pair.fB or opencv.fB > 4 * pair.fB
    for (z, conf), (_, truth, label) in zip(pair.depth(views[0][0], views[1][0]), views):
        box = (label == 1) & (z > 0)
        assert box.sum() > 0.25 * (label == 1).sum()  # 0.13-0.15 while SGBM left its last columns unmatched
        assert np.median(np.abs(z - truth)[box]) < 2.5e-3
        assert np.all(conf[z > 0] > 0)


def test_a_parallel_pair_keeps_opencvs_framing_and_per_view_framing_agrees_on_it():
    rig = make_rig()
    cams = list(rig.cameras.values())
    views = [render_scene(c, (0.0, 0.05, 0.05)) for c in cams]
    auto = StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params())
    assert auto.framing == "opencv" and auto.disp_offset == 0  # the recorded artifacts stay as they were
    per_view = StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params(), framing="per_view")
    for (z, _), (_, truth, _) in zip(per_view.depth(views[0][0], views[1][0]), views):
        m = depth_metrics(z, truth)
        assert m["valid_fraction"] > 0.55 and m["median_abs_err_mm"] < 3.0, m
    with pytest.raises(ValueError, match="framing"):
        StereoPair(("cam0", "cam1"), cams[0], cams[1], _stereo_params(), framing="wide")
