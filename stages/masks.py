"""DVC stage `masks` (foreach task): text-prompted labels for every camera of every episode.

    python -m stages.masks --task stack

Artifact data/masks/<task>/<episode>.zarr: `labels` uint8 (camera, T, H, W), 0 background,
1 manipulated, 2.. context in prompt order; attrs {backend, cameras, label_names, lost_frames
({camera: {object: [frames]}})}. Metrics metrics/masks/<task>.json: iou_manipulated,
iou_context (means over episodes; None without truth), lost_frames (summed over episodes:
(view, frame) pairs with an object lost). `run(...)` is the same stage with explicit folders,
for `ocra perceive`.
"""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline import store
from pipeline.config import load_section
from pipeline.formats import Episode, read_rig
from pipeline.masks.backends import MaskError, make_segmenter, segment_episode
from pipeline.masks.config import MaskParams
from pipeline.masks.metrics import mask_metrics
from pipeline.video import read_video
from stages.common import EpisodeJob, aggregate, run_episodes, task_main, with_metrics

STAGE = "masks"
TARGETS = {"iou_manipulated_min": 0.9}  # issue 3, default simulated Stack demos
_SEGMENTERS: dict[str, object] = {}  # per worker process: models load once, not per episode


def preflight(params: MaskParams) -> None:
    """Fail before any episode runs when the backend lacks its model folders."""
    if params.backend == "grounded_sam2":
        from pipeline.masks.grounded_sam2 import check_model_folders

        check_model_folders(params.grounded_sam2)


def _segmenter(params: MaskParams):
    key = store.hash_params(params)
    if key not in _SEGMENTERS:
        _SEGMENTERS[key] = make_segmenter(params)
    return _SEGMENTERS[key]


def inputs_for(params: MaskParams):
    def inputs(ep: Episode) -> dict[str, Path]:
        rig = read_rig(ep.task_dir)
        files = {"rig": ep.task_dir / "rig.json", "meta": ep.dir / "meta.json"}
        files.update({f"video_{c}": ep.video_path(c) for c in rig.cameras})
        if ep.has_truth:  # the truth backend reads it; metrics read it for every backend
            files["truth"] = ep.truth_path
        return files

    return inputs


def process(job: EpisodeJob) -> dict:
    params: MaskParams = job.params
    ep = job.episode
    rig = read_rig(ep.task_dir)
    meta = ep.meta()
    frames = {c: read_video(ep.video_path(c), expected_frames=meta.n_frames) for c in rig.cameras}
    result = segment_episode(params, ep, rig, frames, meta.prompts, segmenter=_segmenter(params))
    metrics = mask_metrics(result, ep, rig)
    attrs = {"backend": params.backend, "cameras": result.cameras,
             "label_names": result.label_names, "lost_frames": result.lost, "info": result.info}
    store.write_zarr(job.out_path, {"labels": result.labels}, attrs=attrs,
                     manifest=with_metrics(job.manifest, metrics))
    return metrics


def run(raw: Path, out_dir: Path, params: MaskParams | None = None, workers: int | None = None,
        depth_dir: Path | None = None, clouds_dir: Path | None = None) -> dict:
    """Masks for every episode of the raw task folder `raw` into `out_dir`; returns the task's
    metrics. depth_dir / clouds_dir are accepted for a uniform chain signature and unused."""
    params = params if params is not None else load_section(STAGE)
    preflight(params)
    per_episode = run_episodes(STAGE, Path(raw), Path(out_dir), params, process, inputs_for(params),
                               workers=workers)
    metrics = aggregate(per_episode, how={"lost_frames": "sum", "lost_frames_manipulated": "sum"})
    for k in ("lost_frames", "lost_frames_manipulated"):  # counts, not means
        metrics[k] = int(metrics.get(k) or 0)
    metrics["backend"] = params.backend
    metrics["targets"] = dict(TARGETS)
    return metrics


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    task_main(STAGE, task, run, (MaskError,), workers=workers)


if __name__ == "__main__":
    typer.run(main)
