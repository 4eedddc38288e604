"""DVC stage `dataset` (foreach task): training windows' source arrays + train-only statistics.

    python -m stages.dataset --task stack

Reads data/raw/<task> (videos, meta), data/clouds/<task>, data/trajectories/<task> and, when
present, data/tactile_forces/<task>; the labels' rotation mode is tasks.<task>.rotation. Artifact data/dataset/<task>.zarr (layout in
ocra_train/dataset.py); metrics/dataset/<task>.json: episodes, episodes_train/val, frames,
replaced_steps (trajectory steps bridged) and, with truth, label_pos_err_mm_max_median / _max.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError
from pipeline.formats import FormatError, list_episodes
from pipeline.tasks import dataset_path, metrics_path, raw_dir, stage_dir, task_section, task_spec

STAGE = "dataset"


def run(task: str, raw: Path, clouds: Path, trajectories: Path, tactile_forces: Path | None, out: Path,
        params=None, rotation: str | None = None, heading_period_deg: float | None = None) -> dict:
    """Build (or keep, when inputs and params are unchanged) the dataset of one task; its labels'
    rotation mode is the task's spec's (``rotation``, else params.yaml's tasks.<task>.rotation)."""
    from ocra_train.dataset import build_dataset, episode_sources

    params = params if params is not None else task_section(STAGE, task)  # with the task's `params`
    rotation = rotation if rotation is not None else task_spec(task).rotation
    # a yaw label's period (the object's own symmetry) is named beside it; the other modes have none
    period = {}
    if rotation == "yaw":
        period = {"heading_period_deg": heading_period_deg if heading_period_deg is not None
                  else task_spec(task).heading_period_deg}
    tactile = Path(tactile_forces) if tactile_forces is not None and Path(tactile_forces).is_dir() else None
    sources = episode_sources(list_episodes(raw), Path(clouds), Path(trajectories), tactile)
    inputs = {"raw": raw, "clouds": clouds, "trajectories": trajectories}
    if tactile is not None:
        inputs["tactile_forces"] = tactile
    # the task's rotation mode (its spec's) is named beside the params
    manifest = store.make_manifest(STAGE, {"dataset": params, "rotation": rotation, **period}, inputs)
    if store.is_fresh(out, manifest) and "summary" in (store.read_manifest(out) or {}):
        return store.read_manifest(out)["summary"]
    store.clean_stale_temporaries(Path(out).parent)
    return build_dataset(sources, out, params, task, manifest=manifest, rotation=rotation, **period)


def main(task: str = typer.Option(..., help="task name from params.yaml")) -> None:
    try:
        summary = run(task, raw_dir(task), stage_dir("clouds", task), stage_dir("trajectories", task),
                      stage_dir("tactile_forces", task), dataset_path(task))
    except (ParamsError, FormatError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(metrics_path(STAGE, task), summary)
    print(f"{dataset_path(task)}: {summary['episodes']} episodes ({summary['episodes_val']} held out), "
          f"{summary['frames']} frames", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
