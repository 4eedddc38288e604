"""Metric depth for every camera of an episode: backends (truth | sensor | stereo | vggt),
metric scale for up-to-scale backends, and accuracy against truth.

`estimate_depth` is what the depth stage (and `ocra show cloud`) call: it runs the configured
backend, makes up-to-scale output metric from the calibrated baseline, applies the depth range
and rejects unusable depth with an error naming episode, view and frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.depth.backends import DEPTH_BACKENDS, make_depth_backend
from pipeline.depth.base import DepthBackend, DepthError, DepthResult, check_depth, check_finite, clip_depth_range
from pipeline.depth.config import DepthParams, ScaleParams, StereoParams, VggtParams
from pipeline.formats import Episode, Rig

__all__ = [
    "DEPTH_BACKENDS", "DepthBackend", "DepthError", "DepthParams", "DepthResult", "ScaleParams",
    "StereoParams", "VggtParams", "estimate_depth", "make_depth_backend", "read_frames",
]


def read_frames(episode: Episode, rig: Rig, n_frames: int | None = None,
                frame_indices: Sequence[int] | None = None) -> dict[str, np.ndarray]:
    """RGB frames per camera, (T, H, W, 3) uint8, checked against meta.json's n_frames."""
    from pipeline.video import read_video

    out = {}
    for cam in rig.cameras:
        video = read_video(episode.video_path(cam), expected_frames=n_frames)
        out[cam] = video if frame_indices is None else video[list(frame_indices)]
    return out


def estimate_depth(params: DepthParams, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                   frame_indices: Sequence[int] | None = None,
                   backend: DepthBackend | None = None) -> DepthResult:
    """Metric depth (camera, T, H, W) for `frames`; `backend` reuses one already constructed."""
    from pipeline.depth.scale import apply_metric_scale

    backend = backend if backend is not None else make_depth_backend(params)
    n = len(next(iter(frames.values())))
    result = backend(episode, rig, frames, frame_indices=frame_indices)
    check_finite(result, episode, list(rig.cameras), frame_indices)  # before clipping hides NaN
    if result.up_to_scale:
        result = apply_metric_scale(result, rig, params.scale, frame_indices)
    result.depth = clip_depth_range(result.depth, params)
    result.confidence = np.where(result.depth > 0, result.confidence, 0).astype(np.float32)
    check_depth(result, episode, rig, n, frame_indices)
    return result
