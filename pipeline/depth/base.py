"""The depth backends' base types: the Protocol, the result every backend returns, its checks.

A backend turns one episode's synchronized RGB frames into metric z-depth for EVERY camera
(camera, T, H, W) float32 metres, 0 = invalid. Backends that only know depth up to scale
(VGGT) also return their predicted camera poses, and `pipeline.depth.scale` makes them metric
from the calibrated baseline before anything downstream sees the depth. Every backend module
imports this one, never the registry (pipeline.depth.backends) or another backend.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from pipeline.depth.config import DepthParams
from pipeline.formats import Episode, Rig


class DepthError(ValueError):
    """Depth cannot be produced or is unusable; the message names episode, view(s) and frame."""


@dataclass
class DepthResult:
    depth: np.ndarray  # (camera, T, H, W) float32 metres, 0 = invalid
    confidence: np.ndarray  # same shape, float32; 0 where depth is invalid
    cameras: list[str]
    up_to_scale: bool = False  # the backend knows depth only up to scale (made metric by scale.py)
    scale: float | None = None  # the metric scale applied (median over frames); None = not yet
    flagged_frames: list[int] = field(default_factory=list)  # frames a check did not trust
    # (camera, T, 4, 4) predicted camera-from-world poses in the backend's own scale, first
    # camera of each window = world; None for backends that take poses from the calibration
    T_cam_world_pred: np.ndarray | None = None
    # (T,) ids of frames predicted together (sharing one normalisation, hence one scale)
    scale_groups: np.ndarray | None = None
    info: dict = field(default_factory=dict)


class DepthBackend(Protocol):
    def __call__(self, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                 frame_indices: Sequence[int] | None = None) -> DepthResult:
        """frames[camera]: (T, H, W, 3) uint8 RGB; frame_indices: which episode frames those
        are (None = all, in order) so backends reading stored depth return the same frames."""
        ...


def clip_depth_range(depth: np.ndarray, params: DepthParams) -> np.ndarray:
    """Metres outside [min_depth_m, max_depth_m] (and non-finite) become 0 = invalid."""
    depth = np.asarray(depth, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(depth) & (depth >= params.min_depth_m) & (depth <= params.max_depth_m)
    return np.where(ok, depth, np.float32(0))


def _where(episode: Episode) -> str:
    return f"episode {episode.dir}"


def check_finite(result: DepthResult, episode: Episode, cameras: Sequence[str],
                 frame_indices: Sequence[int] | None = None) -> None:
    """NaN or infinite depth is a broken input or backend, never silently a hole."""
    bad = ~np.isfinite(result.depth)
    if bad.any():
        c, t = np.argwhere(bad.any(axis=(2, 3)))[0]
        idx = list(frame_indices) if frame_indices is not None else None
        frame = idx[t] if idx else t
        raise DepthError(f"{_where(episode)}: view {cameras[c]}, frame {frame}: depth has NaN or "
                         f"infinite values ({int(bad.sum())} pixels in all)")


def check_depth(result: DepthResult, episode: Episode, rig: Rig, n_frames: int,
                frame_indices: Sequence[int] | None = None) -> None:
    """Reject depth that no later stage could use, naming episode, view and frame."""
    cams = list(rig.cameras)
    first = rig.cameras[cams[0]]
    expected = (len(cams), n_frames, first.height, first.width)
    for name in ("depth", "confidence"):
        shape = getattr(result, name).shape
        if shape != expected:
            raise DepthError(f"{_where(episode)}: {name} has shape {shape}, expected "
                             f"(camera, T, H, W) = {expected}")
    check_finite(result, episode, cams, frame_indices)
    idx = list(frame_indices) if frame_indices is not None else list(range(n_frames))
    empty = ~(result.depth > 0).any(axis=(2, 3))
    if empty.any():
        c, t = np.argwhere(empty)[0]
        raise DepthError(
            f"{_where(episode)}: view {cams[c]}, frame {idx[t]}: no valid depth at all "
            f"({int(empty.sum())} empty view-frames; a black or missing image, or every pixel "
            f"outside depth.min_depth_m..max_depth_m)")
