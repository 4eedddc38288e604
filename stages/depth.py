"""DVC stage `depth` (foreach task): metric depth for every camera of every episode.

    python -m stages.depth --task stack

Artifact data/depth/<task>/<episode>.zarr: `depth` float32 (camera, T, H, W) metres, 0 =
invalid; `confidence` float32 same shape; attrs {backend, cameras, scale, flagged_frames}.
Metrics metrics/depth/<task>.json: abs_rel, rmse_mm, valid_fraction, scale_err_pct (up-to-scale
backends) against truth, None (skipped) without truth. `run(...)` is the same stage with
explicit folders, for `ocra perceive`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

from pipeline import store
from pipeline.config import load_section
from pipeline.depth import DepthError, estimate_depth, make_depth_backend, read_frames
from pipeline.depth.config import DepthParams
from pipeline.depth.metrics import episode_depth_metrics
from pipeline.formats import Episode
from stages.common import EpisodeJob, aggregate, run_episodes, task_main, with_metrics

STAGE = "depth"
_BACKENDS: dict[str, object] = {}  # per worker process: VGGT weights load once, not per episode


def preflight(params: DepthParams) -> None:
    """Fail before any episode runs when the backend lacks its package or weights."""
    if params.backend == "vggt":
        from pipeline.depth.vggt import preflight as vggt_preflight

        vggt_preflight(params)
    elif params.backend in ("stereo", "fused"):
        make_depth_backend(params)  # cheap: no weights


def _backend(params: DepthParams):
    key = store.hash_params(params)
    if key not in _BACKENDS:
        _BACKENDS[key] = make_depth_backend(params)
    return _BACKENDS[key]


def inputs_for(params: DepthParams):
    def inputs(ep: Episode) -> dict[str, Path]:
        rig = ep.rig()
        files = {"rig": ep.rig_path, "meta": ep.dir / "meta.json"}
        files.update({f"video_{c}": ep.video_path(c) for c in rig.cameras})
        if params.backend == "sensor" and ep.sensor_depth_path.exists():
            files["sensor_depth"] = ep.sensor_depth_path
        if ep.has_truth:  # the truth backend reads it; metrics read it for every backend
            files["truth"] = ep.truth_path
        return files

    return inputs


def process(job: EpisodeJob) -> dict:
    params: DepthParams = job.params
    ep = job.episode
    rig = ep.rig()
    meta = ep.meta()
    frames = read_frames(ep, rig, meta.n_frames)
    result = estimate_depth(params, ep, rig, frames, backend=_backend(params))
    metrics = episode_depth_metrics(result.depth, ep, result.cameras, result.up_to_scale,
                                    max_depth_m=params.max_depth_m)
    metrics["flagged_frames"] = len(result.flagged_frames)
    metrics["predicted_fraction"] = float((result.depth > 0).mean())
    if result.up_to_scale:
        metrics["scale"] = result.scale
    attrs = {"backend": params.backend, "cameras": result.cameras, "scale": result.scale,
             "flagged_frames": result.flagged_frames, "up_to_scale": result.up_to_scale,
             "unit": "m", "info": result.info}
    # quantised to 2^-14 m (0.06 mm, far below any backend's noise) and 1/64: exact binary
    # fractions leave the low mantissa bits zero, so the artifact is ~35 % smaller and faster
    depth = (np.round(result.depth * 2.0**14) / 2.0**14).astype(np.float32)
    conf = (np.round(result.confidence * 64.0) / 64.0).astype(np.float32)
    store.write_zarr(job.out_path, {"depth": depth, "confidence": conf},
                     attrs=attrs, manifest=with_metrics(job.manifest, metrics))
    return metrics


def run(raw: Path, out_dir: Path, params: DepthParams | None = None, workers: int | None = None,
        depth_dir: Path | None = None, masks_dir: Path | None = None, clouds_dir: Path | None = None) -> dict:
    """Depth for every episode of the raw task folder `raw` into `out_dir`; returns the task's
    metrics (means over episodes; flagged_frames summed). The *_dir arguments are accepted for
    a uniform chain signature and unused (depth reads only the raw episodes)."""
    params = params if params is not None else load_section(STAGE)
    preflight(params)
    per_episode = run_episodes(STAGE, Path(raw), Path(out_dir), params, process, inputs_for(params),
                               workers=workers)
    metrics = aggregate(per_episode, how={"flagged_frames": "sum"})
    metrics["flagged_frames"] = int(metrics.get("flagged_frames") or 0)
    metrics["backend"] = params.backend
    return metrics


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    task_main(STAGE, task, run, (DepthError,), workers=workers)


if __name__ == "__main__":
    typer.run(main)
