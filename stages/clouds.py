"""DVC stage `clouds` (foreach task): per-frame object and scene point clouds in the world frame.

    python -m stages.clouds --task stack

Reads data/depth/<task>/<ep>.zarr (`depth`, `confidence`) and data/masks/<task>/<ep>.zarr
(`labels`). Artifact data/clouds/<task>/<ep>.zarr: `object_cloud` float32 (T, N, 4) xyz + label
(1 manipulated, 2.. context; rows past `n_valid` repeat earlier ones), `n_valid` int32 (T,),
`n_manipulated` int32 (T,), `scene_cloud` float32 (T, M, 3), `scene_rgb` uint8 (T, M, 3) when
`clouds.scene_rgb`; attrs {n_points, n_scene_points, label_names, empty_frames, flags}.
Metrics metrics/clouds/<task>.json: chamfer_mm (manipulated cloud vs the true visible surface:
truth depth x truth segmentation, in the views used), accuracy_mm / completeness_mm (the two
directions, medians), empty_frames (summed), n_manipulated_mean.

A task that names `cameras` (tasks.<task>.cameras, pipeline/tasks.py) gets clouds from those
views alone; its manifests then hash the cameras beside the section (``TaskClouds``), so every
other task's artifacts keep theirs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import typer

from pipeline import store
from pipeline.clouds.config import CloudsParams
from pipeline.clouds.fuse import frame_clouds, voxel_downsample
from pipeline.config import load_section
from pipeline.formats import Episode, Rig
from pipeline.tasks import perceived_cameras, stage_dir, task_spec
from stages.common import EpisodeJob, aggregate, run_episodes, task_main, with_metrics

STAGE = "clouds"


class CloudsError(ValueError):
    """Clouds cannot be built; the message names the episode and what is missing."""


@dataclass(frozen=True)
class TaskClouds:
    """The clouds section and the cameras a task's clouds come from (a subset of the rig's)."""

    clouds: CloudsParams
    cameras: tuple[str, ...]


def _views(rig: Rig, cameras, where: str) -> list[int]:
    """Indices (rig order) of the cameras the clouds are built from; empty `cameras`: all."""
    try:
        names = perceived_cameras(rig.cameras, cameras)
    except ValueError as e:
        raise CloudsError(f"{where}: tasks.<task>.{e}, in its rig.json") from None
    return [i for i, c in enumerate(rig.cameras) if c in names]


def inputs_for(params: CloudsParams, depth_dir: Path, masks_dir: Path):
    def inputs(ep: Episode) -> dict[str, Path]:
        files = {"rig": ep.rig_path}
        for name, folder in (("depth", depth_dir), ("masks", masks_dir)):
            art = Path(folder) / f"{ep.episode_id}.zarr"
            if not art.exists():
                raise CloudsError(f"episode {ep.dir}: no {name} artifact at {art} (run the {name} stage first)")
            files[name] = art
        if params.scene_rgb:
            rig = ep.rig()
            files.update({f"video_{c}": ep.video_path(c) for c in rig.cameras})
        if ep.has_truth:  # metrics only
            files["truth"] = ep.truth_path
        return files

    return inputs


def _in_rig_order(arr: np.ndarray, attrs: dict, rig: Rig, what: str, where: str) -> np.ndarray:
    stored = list(attrs.get("cameras") or rig.camera_names)
    missing = [c for c in rig.cameras if c not in stored]
    if missing:
        raise CloudsError(f"{where}: {what} has no camera(s) {missing} (has {stored})")
    return arr[[stored.index(c) for c in rig.cameras]]


def episode_clouds(ep: Episode, rig: Rig, depth: np.ndarray, labels: np.ndarray, params: CloudsParams,
                   confidence: np.ndarray | None = None, rgb: dict[str, np.ndarray] | None = None,
                   views: list[int] | None = None) -> dict:
    """Every frame's clouds for one episode: arrays for the artifact plus per-frame flags.
    `views`: the rig cameras (indices, rig order) the clouds come from; None: all."""
    names = list(rig.cameras)
    views = list(range(len(names))) if views is None else list(views)
    cams = [rig.cameras[names[c]] for c in views]
    if depth.shape != labels.shape:
        raise CloudsError(f"episode {ep.dir}: depth {depth.shape} and masks {labels.shape} differ in "
                          "shape (camera, T, H, W); re-run depth and masks on the same episode")
    T = depth.shape[1]
    obj = np.zeros((T, params.n_points, 4), np.float32)
    scene = np.zeros((T, params.n_scene_points, 3), np.float32)
    scene_rgb = np.zeros((T, params.n_scene_points, 3), np.uint8) if rgb is not None else None
    n_valid, n_manip = np.zeros(T, np.int32), np.zeros(T, np.int32)
    flags: dict[str, list[str]] = {}
    for t in range(T):
        fc = frame_clouds(
            [depth[c, t] for c in views], cams, params,
            labels=[labels[c, t] for c in views],
            rgbs=[rgb[names[c]][t] for c in views] if rgb is not None else None,
            confidences=[confidence[c, t] for c in views] if confidence is not None else None,
            seed=params.seed + t)
        obj[t], scene[t], n_valid[t], n_manip[t] = fc.object_cloud, fc.scene_cloud, fc.n_valid, fc.n_manipulated
        if scene_rgb is not None and fc.scene_rgb is not None:
            scene_rgb[t] = fc.scene_rgb
        if fc.flags:
            flags[str(t)] = fc.flags
    empty = [t for t in range(T) if n_manip[t] < params.min_object_points]
    if len(empty) == T:
        raise CloudsError(
            f"episode {ep.dir}: the manipulated object has fewer than {params.min_object_points} points "
            f"in every frame: its masks (label 1) and valid depth never overlap inside the workspace "
            f"{list(params.workspace_min)}..{list(params.workspace_max)}; check the masks, the depth and "
            "clouds.workspace_min/max")
    out = {"object_cloud": obj, "scene_cloud": scene, "n_valid": n_valid, "n_manipulated": n_manip}
    if scene_rgb is not None:
        out["scene_rgb"] = scene_rgb
    return {"arrays": out, "empty_frames": empty, "flags": flags}


def _true_surface(ep: Episode, rig: Rig, t: int, truth_depth, truth_seg, views: list[int]) -> np.ndarray:
    cams = list(rig.cameras.values())
    parts = [cams[c].depth_to_points(truth_depth[c, t], mask=truth_seg[c, t] == 1, frame="world") for c in views]
    pts = np.concatenate(parts) if parts else np.zeros((0, 3))
    return voxel_downsample(pts.astype(np.float32), 0.002)[0]  # even density over the views


def cloud_metrics(ep: Episode, rig: Rig, object_cloud: np.ndarray, n_valid: np.ndarray,
                  empty_frames: list[int], views: list[int] | None = None) -> dict:
    """Manipulated cloud vs the true visible surface (truth depth where truth segmentation is 1)
    in the `views` the clouds came from (None: every camera)."""
    out = {"empty_frames": len(empty_frames), "chamfer_mm": None, "accuracy_mm": None, "completeness_mm": None}
    if not ep.has_truth:
        return out
    from scipy.spatial import cKDTree

    g = store.open_zarr(ep.truth_path)
    if "depth" not in g or "segmentation" not in g:
        return out
    attrs = dict(g.attrs)
    truth_depth = _in_rig_order(np.asarray(g["depth"][...]), attrs, rig, "truth depth", str(ep.truth_path))
    truth_seg = _in_rig_order(np.asarray(g["segmentation"][...]), attrs, rig, "truth segmentation", str(ep.truth_path))
    chamfer, acc, comp = [], [], []
    for t in range(object_cloud.shape[0]):
        rows = object_cloud[t, : int(n_valid[t])]
        ours = rows[np.rint(rows[:, 3]) == 1, :3]
        ref = _true_surface(ep, rig, t, truth_depth, truth_seg,
                            list(range(len(rig.cameras))) if views is None else views)
        if len(ours) == 0 or len(ref) == 0:
            continue
        d_ours = cKDTree(ref).query(ours)[0]
        d_ref = cKDTree(ours).query(ref)[0]
        chamfer.append(500.0 * (d_ours.mean() + d_ref.mean()))  # mean of both directions, mm
        acc.append(1000.0 * np.median(d_ours))
        comp.append(1000.0 * np.median(d_ref))
    if chamfer:
        out.update(chamfer_mm=float(np.mean(chamfer)), accuracy_mm=float(np.median(acc)),
                   completeness_mm=float(np.median(comp)))
    return out


def process(job: EpisodeJob) -> dict:
    params, cameras = (job.params.clouds, job.params.cameras) if isinstance(job.params, TaskClouds) \
        else (job.params, ())
    ep = job.episode
    rig = ep.rig()
    views = _views(rig, cameras, f"episode {ep.dir}")
    d_arrays, d_attrs = store.read_zarr(job.inputs["depth"], ["depth", "confidence"])
    m_arrays, m_attrs = store.read_zarr(job.inputs["masks"], ["labels"])
    depth = _in_rig_order(d_arrays["depth"], d_attrs, rig, "depth", str(job.inputs["depth"]))
    conf = _in_rig_order(d_arrays["confidence"], d_attrs, rig, "confidence", str(job.inputs["depth"]))
    labels = _in_rig_order(m_arrays["labels"], m_attrs, rig, "labels", str(job.inputs["masks"]))
    rgb = None
    if params.scene_rgb:
        from pipeline.depth import read_frames

        rgb = read_frames(ep, rig, depth.shape[1])
    res = episode_clouds(ep, rig, depth, labels, params, confidence=conf, rgb=rgb, views=views)
    arrays = res["arrays"]
    metrics = cloud_metrics(ep, rig, arrays["object_cloud"], arrays["n_valid"], res["empty_frames"], views)
    metrics["n_manipulated_mean"] = float(arrays["n_manipulated"].mean())
    attrs = {"n_points": params.n_points, "n_scene_points": params.n_scene_points, "frame": "world",
             "label_names": m_attrs.get("label_names"), "cameras": [rig.camera_names[c] for c in views],
             "depth_backend": d_attrs.get("backend"), "masks_backend": m_attrs.get("backend"),
             "empty_frames": res["empty_frames"], "flags": res["flags"]}
    store.write_zarr(job.out_path, arrays, attrs=attrs,
                     frame_axes={"object_cloud": 1, "scene_cloud": 1, "scene_rgb": 1},
                     manifest=with_metrics(job.manifest, metrics))
    return metrics


def run(raw: Path, out_dir: Path, params: CloudsParams | None = None, workers: int | None = None,
        depth_dir: Path | None = None, masks_dir: Path | None = None, clouds_dir: Path | None = None,
        cameras: tuple[str, ...] = ()) -> dict:
    """Clouds for every episode of `raw` from the depth and masks artifacts (default
    data/depth/<task> and data/masks/<task>, task = raw's folder name); returns the metrics.
    `cameras`: the rig cameras the clouds come from (empty: all). clouds_dir is accepted for a
    uniform chain signature and unused (out_dir is the output)."""
    params = params if params is not None else load_section(STAGE)
    # a subset is hashed with the section; all cameras hash the section alone, as before the option
    job_params = TaskClouds(params, tuple(cameras)) if cameras else params
    raw = Path(raw)
    depth_dir = Path(depth_dir) if depth_dir is not None else stage_dir("depth", raw.name)
    masks_dir = Path(masks_dir) if masks_dir is not None else stage_dir("masks", raw.name)
    per_episode = run_episodes(STAGE, raw, Path(out_dir), job_params, process,
                               inputs_for(params, depth_dir, masks_dir), workers=workers)
    metrics = aggregate(per_episode, how={"empty_frames": "sum"})
    metrics["empty_frames"] = int(metrics.get("empty_frames") or 0)
    return metrics


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    from functools import partial

    from pipeline.config import ParamsError

    try:
        cameras = task_spec(task).cameras
    except ParamsError as e:
        raise SystemExit(f"error: {e}") from None
    task_main(STAGE, task, partial(run, cameras=cameras), (CloudsError,), upstream=('depth', 'masks'),
              workers=workers)


if __name__ == "__main__":
    typer.run(main)
