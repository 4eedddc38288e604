"""Mask quality against the simulator's segmentation: IoU per label, and lost frames.

IoU is averaged over every (view, frame) in which the object is visible in the truth or in
the prediction (frames where both are empty say nothing). Truth labels beyond the prompted
objects (distractors) count as background, as they do for every backend.
"""

from __future__ import annotations

import numpy as np

from pipeline.formats import Episode, Rig
from pipeline.masks.base import MaskResult


def iou_per_label(pred: np.ndarray, truth: np.ndarray, n_labels: int) -> dict[int, float | None]:
    """Mean IoU for labels 1..n_labels-1 over the leading (view, frame) axes of (..., H, W)."""
    out: dict[int, float | None] = {}
    for k in range(1, n_labels):
        p, t = pred == k, truth == k
        inter = (p & t).sum(axis=(-2, -1)).ravel()
        union = (p | t).sum(axis=(-2, -1)).ravel()
        seen = union > 0
        out[k] = float(np.mean(inter[seen] / union[seen])) if seen.any() else None
    return out


def read_truth_segmentation(episode: Episode, rig: Rig) -> np.ndarray | None:
    """Truth labels (camera, T, H, W) in rig camera order, or None without truth."""
    if not episode.has_truth:
        return None
    from pipeline.store import open_zarr

    g = open_zarr(episode.truth_path)
    if "segmentation" not in g:
        return None
    stored = list(g.attrs.get("cameras", rig.camera_names))
    seg = np.asarray(g["segmentation"][...])
    return seg[[stored.index(c) for c in rig.cameras]]


def mask_metrics(result: MaskResult, episode: Episode, rig: Rig) -> dict:
    """Per-episode figures; IoU keys are None when the episode has no truth."""
    n = len(result.label_names)
    metrics: dict = {
        "lost_frames": result.lost_count(),
        "lost_frames_manipulated": result.lost_count(1),
        "iou_manipulated": None,
        "iou_context": None,
    }
    truth = read_truth_segmentation(episode, rig)
    if truth is None:
        return metrics
    if truth.shape != result.labels.shape:
        raise ValueError(f"{episode.truth_path}: segmentation shape {truth.shape} differs from "
                         f"the masks {result.labels.shape}")
    truth = np.where(truth < n, truth, 0)
    ious = iou_per_label(result.labels, truth, n)
    metrics["iou_manipulated"] = ious.get(1)
    context = [v for k, v in ious.items() if k >= 2 and v is not None]
    metrics["iou_context"] = float(np.mean(context)) if context else None
    for k in range(1, n):
        for c, cam in enumerate(result.cameras):
            metrics[f"iou_{cam}_label{k}"] = iou_per_label(result.labels[c], truth[c], n)[k]
    return metrics
