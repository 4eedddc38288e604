"""Depth accuracy against the simulator's truth: AbsRel, RMSE (mm), valid fraction, scale error,
and the median error and valid fraction on the manipulated object's own pixels (truth label 1).

All figures are computed on the pixels where truth is valid (finite, > 0 and within the depth
range the backends report: far background beyond `max_depth_m` is not scored). AbsRel and
RMSE use the pixels where the prediction is valid too; `valid_fraction` says how many of the
truth pixels got a prediction at all. Metrics code may read truth/; without it every figure
is None (reported as skipped), never an error.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

DEPTH_METRIC_KEYS = ("abs_rel", "rmse_mm", "median_abs_err_mm", "valid_fraction", "scale_err_pct",
                     "object_median_abs_err_mm", "object_valid_fraction")
MANIPULATED_LABEL = 1  # truth segmentation: 1 is the manipulated object


def _truth_valid(truth: np.ndarray, max_depth_m: float | None) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(truth) & (truth > 0)
        if max_depth_m is not None:
            ok &= truth <= max_depth_m
    return ok


def depth_metrics(pred: np.ndarray, truth: np.ndarray, max_depth_m: float | None = None) -> dict:
    """abs_rel, rmse_mm, median_abs_err_mm, valid_fraction for any matching shapes."""
    pred, truth = np.asarray(pred), np.asarray(truth)
    if pred.shape != truth.shape:
        raise ValueError(f"depth metrics: prediction {pred.shape} and truth {truth.shape} differ")
    t_ok = _truth_valid(truth, max_depth_m)
    n_truth = int(np.count_nonzero(t_ok))
    none = {"abs_rel": None, "rmse_mm": None, "median_abs_err_mm": None}
    if n_truth == 0:
        return {**none, "valid_fraction": None}
    with np.errstate(invalid="ignore"):
        both = t_ok & (pred > 0)  # NaN > 0 is False: non-finite predictions count as missing
    out = {"valid_fraction": float(np.count_nonzero(both) / n_truth)}
    if not out["valid_fraction"]:
        return {**none, **out}
    t = truth[both].astype(np.float64)  # only the scored pixels go to float64
    err = pred[both].astype(np.float64) - t
    abs_err = np.abs(err)
    out["abs_rel"] = float(np.mean(abs_err / t))
    out["rmse_mm"] = float(1000.0 * np.sqrt(np.mean(err * err)))
    out["median_abs_err_mm"] = float(1000.0 * np.median(abs_err))
    return out


def scale_error_pct(pred: np.ndarray, truth: np.ndarray, max_depth_m: float | None = None) -> float | None:
    """How far the prediction's overall scale is from truth: 100 * |median(pred / truth) - 1|."""
    pred, truth = np.asarray(pred), np.asarray(truth)
    with np.errstate(invalid="ignore"):
        both = _truth_valid(truth, max_depth_m) & (pred > 0)
    if not both.any():
        return None
    ratio = pred[both].astype(np.float64) / truth[both]
    return float(100.0 * abs(np.median(ratio) - 1.0))


def read_truth_depth(episode, cameras: Sequence[str], frame_indices: Sequence[int] | None = None,
                     name: str = "depth"):
    """Truth z-depth (camera, T, H, W) in the given camera order, or None without truth
    (`name="segmentation"`: the truth labels, the same way)."""
    if not episode.has_truth:
        return None
    from pipeline.store import open_zarr

    g = open_zarr(episode.truth_path)
    if name not in g:
        return None
    stored = g.attrs.get("cameras")
    order = [list(stored).index(c) for c in cameras] if stored else list(range(len(cameras)))
    arr = g[name]
    data = arr[...] if frame_indices is None else arr[:, list(frame_indices)]
    return np.asarray(data)[order]


def episode_depth_metrics(depth: np.ndarray, episode, cameras: Sequence[str], up_to_scale: bool,
                          max_depth_m: float | None = None,
                          frame_indices: Sequence[int] | None = None) -> dict:
    """Every DEPTH_METRIC_KEYS figure for one episode (None where truth or scale do not apply)."""
    truth = read_truth_depth(episode, cameras, frame_indices)
    if truth is None:
        return {k: None for k in DEPTH_METRIC_KEYS}
    out = depth_metrics(depth, truth, max_depth_m)
    out["scale_err_pct"] = scale_error_pct(depth, truth, max_depth_m) if up_to_scale else None
    out["object_median_abs_err_mm"] = out["object_valid_fraction"] = None
    seg = read_truth_depth(episode, cameras, frame_indices, name="segmentation")
    if seg is not None and seg.shape == truth.shape and (seg == MANIPULATED_LABEL).any():
        # on the manipulated object's own pixels: the figure the object cloud depends on
        on = seg == MANIPULATED_LABEL
        obj = depth_metrics(depth[on], truth[on], max_depth_m)
        out["object_median_abs_err_mm"], out["object_valid_fraction"] = obj["median_abs_err_mm"], obj["valid_fraction"]
    return out
