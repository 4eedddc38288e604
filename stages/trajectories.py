"""DVC stage `trajectories` (foreach task): the manipulated object's SE(3) trajectory per episode.

    python -m stages.trajectories --task stack

Reads data/clouds/<task>/<episode>.zarr (`object_cloud` (T, N, 4), label 1 = manipulated;
`n_valid` (T,) when present). Artifact data/trajectories/<task>/<episode>.zarr: `relative`
(T-1, 4, 4) world-frame motion T_{t+1} inv(T_t), `poses` (T, 4, 4) T_world_object (object
frame at the first cloud's centroid, world axes), `fitness`, `inlier_rmse` (T-1,), `flagged`
(T-1,) bool (failed the quality gate first time), `recovered` (T-1,) bool (a retry passed).
Metrics metrics/trajectories/<task>.json: rot_err_deg_median/p95, trans_err_mm_median/p95
(pooled over every step of every episode), the same medians over the steps in which the object
moves (`*_moving`; most steps of a pick-and-place are at rest), the moving-step rotation error
without its unobservable part about a cylinder's axis (`rot_err_deg_median_moving_off_axis`),
drift_mm_median / drift_mm_max (over episodes), body_point_err_mm_median (a body point, the true
origin at frame 0, carried by the estimate vs truth, pooled over every frame), flagged_steps (summed); error keys None without
truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from pipeline import store
from pipeline.config import load_section
from pipeline.executor import threads_per_item
from pipeline.formats import Episode
from pipeline.registration.config import TrajectoryParams
from pipeline.registration.metrics import (body_point_errors_mm, moving_steps, off_axis_rotation_errors, read_truth_object_poses,
                                           read_truth_symmetry_axis, step_errors, trajectory_metrics)
from pipeline.registration.registrars import normal_threads
from pipeline.registration.track import TrajectoryError, manipulated_points, track_clouds
from pipeline.tasks import stage_dir
from stages.common import EpisodeJob, aggregate, run_episodes, task_main, with_metrics

STAGE = "trajectories"
# issue 3 targets (default simulated Stack demos)
TARGETS = {"rot_err_deg_median_max": 1.0, "trans_err_mm_median_max": 2.0, "drift_mm_max": 10.0}


def inputs_for(clouds_dir: Path):
    def inputs(ep: Episode) -> dict[str, Path]:
        clouds = Path(clouds_dir) / f"{ep.episode_id}.zarr"
        if not clouds.exists():
            raise TrajectoryError(f"episode {ep.dir}: no object clouds at {clouds} "
                                  "(run the clouds stage first)")
        files = {"clouds": clouds}
        if ep.has_truth:  # metrics only
            files["truth"] = ep.truth_path
        return files

    return inputs


def process(job: EpisodeJob) -> dict:
    params: TrajectoryParams = job.params
    ep = job.episode
    arrays, _ = store.read_zarr(job.inputs["clouds"])
    if "object_cloud" not in arrays:
        raise TrajectoryError(f"{job.inputs['clouds']}: no array 'object_cloud'")
    clouds = manipulated_points(arrays["object_cloud"], arrays.get("n_valid"))
    with normal_threads(threads_per_item()):  # a lone episode: normals on every core
        traj = track_clouds(clouds, params, where=f"episode {ep.dir}")
    truth = read_truth_object_poses(ep)
    axis = read_truth_symmetry_axis(ep)
    metrics = trajectory_metrics(traj.relative, traj.flagged, truth, traj.recovered, axis)
    if truth is not None:  # per-step errors travel along so the task figures pool all steps
        rot, trans = step_errors(traj.relative, truth)
        metrics["step_rot_err_deg"], metrics["step_trans_err_mm"] = rot.tolist(), trans.tolist()
        metrics["step_moving"] = moving_steps(truth).tolist()
        metrics["step_body_point_err_mm"] = body_point_errors_mm(traj.relative, truth).tolist()
        if axis is not None:
            off = off_axis_rotation_errors(traj.relative, truth, axis)
            metrics["step_rot_err_off_axis_deg"] = off.tolist()
    attrs = {"method": params.method, "reference": params.reference, "step_methods": traj.methods,
             "object_frame": "origin at the first usable cloud's centroid, world axes",
             "points_per_frame": [len(c) for c in clouds]}
    store.write_zarr(job.out_path, {
        "relative": traj.relative, "poses": traj.poses, "fitness": traj.fitness,
        "inlier_rmse": traj.inlier_rmse, "flagged": traj.flagged, "recovered": traj.recovered,
    }, attrs=attrs, frame_axes={"relative": 1, "poses": 1}, manifest=with_metrics(job.manifest, metrics))
    return metrics


def _pooled(per_episode: list[dict], key: str, moving_only: bool = False) -> np.ndarray:
    vals = []
    for m in per_episode:
        v = m.get(key) or []
        if moving_only:
            v = [x for x, mv in zip(v, m.get("step_moving") or []) if mv]
        vals.extend(v)
    return np.asarray(vals, dtype=float)


def summarise(per_episode: list[dict]) -> dict:
    """Task figures: step errors pooled over every step of every episode (and over the steps
    in which the object moves), drift as the median over episodes."""
    plain = [{k: v for k, v in m.items() if not k.startswith("step_")} for m in per_episode]
    out = aggregate(plain, how={"flagged_steps": "sum", "unrecovered_steps": "sum", "drift_mm": "median",
                                "moving_steps": "sum"})
    out["drift_mm_median"] = out.pop("drift_mm", None)
    out["drift_mm_max"] = max((m["drift_mm"] for m in plain if m.get("drift_mm") is not None), default=None)
    for name, key in (("rot_err_deg", "step_rot_err_deg"), ("trans_err_mm", "step_trans_err_mm")):
        vals = _pooled(per_episode, key)
        out[f"{name}_median"] = float(np.median(vals)) if len(vals) else None
        out[f"{name}_p95"] = float(np.percentile(vals, 95)) if len(vals) else None
        moving = _pooled(per_episode, key, moving_only=True)
        out[f"{name}_median_moving"] = float(np.median(moving)) if len(moving) else None
    body = _pooled(per_episode, "step_body_point_err_mm")  # every frame, not only steps
    out["body_point_err_mm_median"] = float(np.median(body)) if len(body) else None
    off = _pooled(per_episode, "step_rot_err_off_axis_deg", moving_only=True)
    out["rot_err_deg_median_moving_off_axis"] = float(np.median(off)) if len(off) else None
    for k in ("flagged_steps", "unrecovered_steps", "moving_steps"):  # counts, not means
        out[k] = int(out[k]) if out.get(k) is not None else None
    out["flagged_steps"] = out["flagged_steps"] or 0
    return out


def run(raw: Path, out_dir: Path, params: TrajectoryParams | None = None, workers: int | None = None,
        depth_dir: Path | None = None, clouds_dir: Path | None = None) -> dict:
    """Trajectories for every episode of `raw` from the clouds in `clouds_dir` (default
    data/clouds/<task>, task = raw's folder name); returns the task's metrics."""
    params = params if params is not None else load_section(STAGE)
    raw = Path(raw)
    clouds_dir = Path(clouds_dir) if clouds_dir is not None else stage_dir("clouds", raw.name)
    per_episode = run_episodes(STAGE, raw, Path(out_dir), params, process, inputs_for(clouds_dir),
                               workers=workers)
    metrics = summarise(per_episode)
    metrics["method"] = params.method
    metrics["targets"] = dict(TARGETS)
    return metrics


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    task_main(STAGE, task, run, (TrajectoryError,), upstream=('clouds',), workers=workers)


if __name__ == "__main__":
    typer.run(main)
