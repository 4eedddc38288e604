"""DVC stage `tactile_flow` (foreach task): DIS displacement fields of every pad and frame.

    python -m stages.tactile_flow --task weight_sort

Artifact data/tactile_flow/<task>/<episode>.zarr: `flow` float32 (pad, T, H, W, 2) pixels from
the pad's unloaded first frame (x = column, y = row); attrs {pads, preset, finest_scale}.
Episodes without tactile.zarr are skipped (empty metrics). Metrics
metrics/tactile/flow_<task>.json: `dis_epe_px_median` (median end-point error over the loaded
pixels, true motion > tactile_flow.loaded_threshold_px), `dis_epe_px_median_all`, p90 (None
without truth), and `ms_per_pad_frame` over the episodes this run computed (only in the
metrics file: an artifact holding a timing would differ in its bytes on every run).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.formats import Episode, FormatError
from pipeline.tactile.config import TactileFlowParams
from pipeline.tactile.flow import epe_stats, flow_from_reference, make_dis
from pipeline.tasks import raw_dir, stage_dir
from stages.common import EpisodeJob, aggregate, run_episodes, with_metrics

STAGE = "tactile_flow"


def metrics_file(task: str) -> Path:
    return Path("metrics") / "tactile" / f"flow_{task}.json"


def inputs_for(ep: Episode) -> dict[str, Path]:
    files = {"meta": ep.dir / "meta.json"}
    if ep.tactile_path.exists():
        files["tactile"] = ep.tactile_path
    if ep.has_truth:
        files["truth"] = ep.truth_path
    return files


def read_tactile(ep: Episode) -> tuple[np.ndarray, list[str]]:
    g = store.open_zarr(ep.tactile_path)
    if "frames" not in g:
        raise FormatError(f"{ep.tactile_path}: no array 'frames' (uint8 (pad, T, H, W))")
    frames = g["frames"][...]
    if frames.dtype != np.uint8 or frames.ndim != 4:
        raise FormatError(f"{ep.tactile_path}/frames: expected uint8 (pad, T, H, W), got {frames.dtype} {frames.shape}")
    pads = list(g.attrs.get("pads") or [f"pad{i}" for i in range(frames.shape[0])])
    return frames, pads


def true_displacement(ep: Episode) -> np.ndarray | None:
    """Truth (pad, T, H, W, 2) px, for metrics only (None when absent)."""
    if not ep.has_truth:
        return None
    g = store.open_zarr(ep.truth_path)
    return g["tactile_displacement"][...].astype(np.float32) if "tactile_displacement" in g else None


def process(job: EpisodeJob) -> dict:
    import cv2

    cv2.setNumThreads(1)
    p: TactileFlowParams = job.params
    ep = job.episode
    if not ep.tactile_path.exists():
        return {}
    frames, pads = read_tactile(ep)
    dis = make_dis(p)
    t0 = time.perf_counter()
    flow = np.stack([flow_from_reference(frames[i], p, dis) for i in range(frames.shape[0])])
    ms = 1000 * (time.perf_counter() - t0) / max(1, frames.shape[0] * (frames.shape[1] - 1))
    metrics: dict = {}
    true = true_displacement(ep)
    if true is not None and true.shape == flow.shape:
        s = epe_stats(flow[:, 1:], true[:, 1:], p.loaded_threshold_px)
        metrics.update({
            "dis_epe_px_median": s["epe_px_median_loaded"],
            "dis_epe_px_median_all": s["epe_px_median_all"],
            "dis_epe_px_p90": s["epe_px_p90_loaded"],
            "dis_rel_epe_median": s["rel_epe_loaded"],
            "true_motion_px_max": s["true_px_max"],
        })
    else:
        metrics.update(dis_epe_px_median=None, dis_epe_px_median_all=None)
    attrs = {"pads": pads, "preset": p.preset, "finest_scale": p.finest_scale, "unit": "px"}
    store.write_zarr(job.out_path, {"flow": flow.astype(p.dtype)}, attrs=attrs,
                     frame_axes={"flow": 2}, manifest=with_metrics(job.manifest, metrics))
    # the timing stays out of the artifact: its bytes must not depend on the machine's speed
    return {**metrics, "ms_per_pad_frame": ms}


def run(raw: Path, out_dir: Path, params: TactileFlowParams | None = None, workers: int | None = None) -> dict:
    params = params if params is not None else load_section(STAGE)
    per_episode = run_episodes(STAGE, Path(raw), Path(out_dir), params, process, inputs_for, workers=workers)
    per_episode = [m for m in per_episode if m]
    how = {k: "median" for k in ("dis_epe_px_median", "dis_epe_px_median_all", "dis_epe_px_p90")}
    metrics = aggregate(per_episode, how=how | {"true_motion_px_max": "max"})
    metrics.update(preset=params.preset, finest_scale=params.finest_scale)
    return metrics


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         workers: int = typer.Option(None, help="episodes in parallel (default: one per core)")) -> None:
    try:
        metrics = run(raw_dir(task), stage_dir(STAGE, task), load_section(STAGE), workers)
    except (ParamsError, FormatError) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(metrics_file(task), metrics)
    print(f"{stage_dir(STAGE, task)}: flow for {metrics['episodes']} episode(s), "
          f"DIS EPE median {metrics.get('dis_epe_px_median')} px", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
