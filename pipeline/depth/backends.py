"""Depth backends: the registry keyed by `depth.backend`, and the two that read stored depth.

The Protocol, the result type and its checks are pipeline.depth.base's.

`fused` keeps the sensor's depth and fills its holes from stereo (pipeline.depth.fused).
`truth` reads the simulator's depth (the oracle); it is the only code besides metrics that may
open truth/ (docs/developing.md, "Ground truth is fenced").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from pipeline.depth.base import DepthBackend, DepthError, DepthResult
from pipeline.depth.config import DepthParams
from pipeline.formats import Episode, Rig


def _select_frames(arr, frame_indices: Sequence[int] | None) -> np.ndarray:
    if frame_indices is None:
        return np.asarray(arr[...])
    return np.asarray(arr[:, list(frame_indices)])


def _camera_order(attrs: dict, n: int, rig: Rig, where: str) -> list[int]:
    """Index of each rig camera inside a stored (camera, ...) array."""
    stored = attrs.get("cameras")
    if stored is None:
        if n != len(rig.cameras):
            raise DepthError(f"{where}: {n} cameras stored, rig.json names {len(rig.cameras)}")
        return list(range(n))
    missing = [c for c in rig.cameras if c not in stored]
    if missing:
        raise DepthError(f"{where}: no depth for camera(s) {missing} (stored: {stored})")
    return [list(stored).index(c) for c in rig.cameras]


class TruthDepth:
    """The simulator's rendered z-depth (truth/truth.zarr `depth`): the upper bound."""

    def __init__(self, params: DepthParams):
        self.params = params

    def __call__(self, episode, rig, frames, frame_indices=None) -> DepthResult:
        from pipeline.store import open_zarr

        if not episode.has_truth:
            raise DepthError(
                f"episode {episode.dir}: depth.backend=truth needs the simulator's truth/ "
                "folder, which recorded episodes do not have; use sensor, stereo or vggt")
        g = open_zarr(episode.truth_path)
        if "depth" not in g:
            raise DepthError(f"{episode.truth_path}: no array 'depth' for depth.backend=truth")
        order = _camera_order(dict(g.attrs), g["depth"].shape[0], rig, str(episode.truth_path))
        depth = _select_frames(g["depth"], frame_indices)[order].astype(np.float32)
        return DepthResult(depth, (depth > 0).astype(np.float32), list(rig.cameras))


class SensorDepth:
    """The episode's recorded depth (depth.zarr, uint16 millimetres, 0 = no return)."""

    def __init__(self, params: DepthParams):
        self.params = params

    def __call__(self, episode, rig, frames, frame_indices=None) -> DepthResult:
        from pipeline.store import open_zarr

        path = episode.sensor_depth_path
        if not path.exists():
            raise DepthError(
                f"episode {episode.dir}: depth.backend=sensor, but the episode has no "
                f"{path.name} (record depth, or choose depth.backend=stereo or vggt)")
        g = open_zarr(path)
        if "depth" not in g:
            raise DepthError(f"{path}: no array 'depth' (expected uint16 mm, (camera, T, H, W))")
        order = _camera_order(dict(g.attrs), g["depth"].shape[0], rig, str(path))
        depth_mm = _select_frames(g["depth"], frame_indices)[order]
        depth = depth_mm.astype(np.float32) / 1000.0
        return DepthResult(depth, (depth > 0).astype(np.float32), list(rig.cameras))


def _stereo(params: DepthParams):
    from pipeline.depth.stereo import StereoDepth

    return StereoDepth(params)


def _vggt(params: DepthParams):
    from pipeline.depth.vggt import VggtDepth

    return VggtDepth(params)


def _fused(params: DepthParams):
    from pipeline.depth.fused import FusedDepth

    return FusedDepth(params, sensor=SensorDepth(params), stereo=_stereo(params))


# keyed by params `depth.backend`; constructing a backend checks what it needs (weights, SDK)
DEPTH_BACKENDS: dict[str, Callable[[DepthParams], DepthBackend]] = {
    "truth": TruthDepth,
    "sensor": SensorDepth,
    "stereo": _stereo,
    "vggt": _vggt,
    "fused": _fused,
}


def make_depth_backend(params: DepthParams) -> DepthBackend:
    if params.backend not in DEPTH_BACKENDS:
        raise DepthError(f"depth.backend={params.backend!r} is not one of {', '.join(DEPTH_BACKENDS)}")
    return DEPTH_BACKENDS[params.backend](params)
