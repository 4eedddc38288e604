"""DVC stage `quality` (foreach task): truth-free perception figures, for recorded tasks above all.

    python -m stages.quality --task stack

Reads data/raw/<task>/rig.json (or an episode's own) and data/depth/<task>, data/masks/<task> and
data/trajectories/<task> (every episode's artifact; no truth). Writes metrics/quality/<task>.json {episodes, object_depth_valid {camera},
object_seen {camera}, cross_view_agreement, inlier_rmse_mm_median, flagged_step_fraction, unrecovered_steps, checks
[{figure, value, limit, ok, episodes_off, hint}], ok} and reports/quality/<task>.md (the same
as a table, with what to look at when a figure is off: pipeline/quality.py). It never fails on
a figure that is off: it says so, and names the episodes.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.formats import FormatError, Rig, list_episodes, read_episode_rig
from pipeline.quality import QualityParams, cross_view_agreement, mask_depth_figures, registration_figures, report_markdown, task_quality
from pipeline.tasks import metrics_path, raw_dir, stage_dir

STAGE = "quality"


class QualityError(ValueError):
    """An upstream artifact is missing or doesn't match; the message names it."""


def reports_path(task: str) -> Path:
    return Path("reports") / STAGE / f"{task}.md"


def _in_order(arr: np.ndarray, stored: list[str], cameras: list[str], where: str) -> np.ndarray:
    missing = [c for c in cameras if c not in stored]
    if missing:
        raise QualityError(f"{where}: no camera(s) {missing} (has {stored}); re-run that stage")
    return arr[[stored.index(c) for c in cameras]]


def episode_quality(job: tuple[str, Path, Path, Path, Rig, QualityParams]) -> dict:
    """One episode's figures from its depth, masks and trajectory artifacts and the rig."""
    episode_id, depth_path, masks_path, traj_path, rig, params = job
    for name, path in (("depth", depth_path), ("masks", masks_path), ("trajectories", traj_path)):
        if not Path(path).exists():
            raise QualityError(f"episode {episode_id}: no {name} artifact at {path} (run the {name} stage first)")
    d, d_attrs = store.read_zarr(depth_path, ["depth"])
    m, m_attrs = store.read_zarr(masks_path, ["labels"])
    cameras = rig.camera_names
    depth = _in_order(d["depth"], list(d_attrs.get("cameras") or cameras), cameras, str(depth_path))
    labels = _in_order(m["labels"], list(m_attrs.get("cameras") or cameras), cameras, str(masks_path))
    t, _ = store.read_zarr(traj_path, ["inlier_rmse", "flagged", "recovered"])
    return {**mask_depth_figures(depth, labels, cameras, params.min_object_pixels),
            "cross_view_agreement": cross_view_agreement(depth, labels, rig.cameras, params.cross_view_frame_stride),
            **registration_figures(t["inlier_rmse"], t["flagged"], t.get("recovered"))}


def run(task: str, raw: Path, depth_dir: Path, masks_dir: Path, traj_dir: Path,
        params: QualityParams | None = None, workers: int | None = None) -> dict:
    from pipeline.executor import run_map

    params = params if params is not None else load_section(STAGE)
    episodes = [ep.episode_id for ep in list_episodes(raw)]
    if not episodes:
        raise QualityError(f"{raw}: no episodes")
    jobs = [(e, Path(depth_dir) / f"{e}.zarr", Path(masks_dir) / f"{e}.zarr", Path(traj_dir) / f"{e}.zarr",
             read_episode_rig(Path(raw) / "episodes" / e), params) for e in episodes]
    per_episode = run_map(episode_quality, jobs, workers=workers, desc=f"quality {task}", names=episodes)
    return task_quality(dict(zip(episodes, per_episode)), params)


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    try:
        figures = run(task, raw_dir(task), stage_dir("depth", task), stage_dir("masks", task),
                      stage_dir("trajectories", task), workers=workers)
    except (ParamsError, FormatError, QualityError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(metrics_path(STAGE, task), figures)
    report = reports_path(task)
    report.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(report) as tmp:
        tmp.write_text(report_markdown(task, figures))
    off = [c["figure"] for c in figures["checks"] if c["ok"] is False]
    print(f"{report}: {task} perception quality, " + (f"off: {', '.join(off)}" if off else "every figure within its limit"),
          file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
