"""depth.backend = fused: a depth sensor's frames, with stereo filling the sensor's holes.

A rig with a depth camera and a calibrated RGB pair has two depths of unequal kind. The sensor
(an active stereo unit such as a RealSense) is accurate on blank surfaces and fails in patches:
the occlusion shadow beside a foreground object, dark and shiny surfaces, edges. Passive stereo
is the other way round: good on texture, and on a plain surface it only guesses from the
surface's edges. So the sensor's depth is kept wherever it has any, and stereo's only fills the
sensor's holes. Averaging the two where both exist would pull the sensor's millimetre toward
stereo's guess on a blank object (the sim's red cup: 0.7 mm against 9 mm, docs/perception.md).

Where both have depth and differ by more than ``fused.max_disagreement_m`` the pixel is dropped:
those are mostly the sensor's flying pixels at object edges, depth interpolated between the
two sides, which no camera saw. 0 keeps the sensor's depth there.

The backend receives the two backends it fuses (pipeline.depth.backends builds them), so this
module imports the base types only.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.depth.base import DepthBackend, DepthResult, clip_depth_range
from pipeline.depth.config import DepthParams


class FusedDepth:
    """Sensor depth where the sensor has it, stereo in its holes; confidence 1 for the sensor's
    pixels, stereo's own (left-right agreement x texture) for the filled ones."""

    def __init__(self, params: DepthParams, sensor: DepthBackend, stereo: DepthBackend):
        self.params = params
        self.sensor = sensor
        self.stereo = stereo

    def __call__(self, episode, rig, frames, frame_indices: Sequence[int] | None = None) -> DepthResult:
        sensed = self.sensor(episode, rig, frames, frame_indices=frame_indices)
        matched = self.stereo(episode, rig, frames, frame_indices=frame_indices)
        depth, conf, counts = fuse(sensed.depth, sensed.confidence, matched.depth, matched.confidence, self.params)
        info = {**matched.info, **counts}
        return DepthResult(depth, conf, list(rig.cameras), info=info)


def fuse(sensor_depth: np.ndarray, sensor_conf: np.ndarray, stereo_depth: np.ndarray, stereo_conf: np.ndarray,
         params: DepthParams) -> tuple[np.ndarray, np.ndarray, dict]:
    """(depth, confidence, shares of the pixels) from a sensor's depth and stereo's, any same
    shape (the batch backend's (camera, T, H, W), online perception's one frame)."""
    s = clip_depth_range(sensor_depth, params)  # the sensor's out-of-range returns are holes too
    st = clip_depth_range(stereo_depth, params)
    have_s, have_st = s > 0, st > 0
    filled = ~have_s & have_st
    depth = np.where(have_s, s, st)
    conf = np.where(have_s, np.where(sensor_conf > 0, sensor_conf, 1.0), stereo_conf)
    dropped = np.zeros_like(have_s)
    limit = params.fused.max_disagreement_m
    if limit > 0:
        dropped = have_s & have_st & (np.abs(s - st) > limit)
        depth = np.where(dropped, 0, depth)
    conf = np.where(depth > 0, conf, 0).astype(np.float32)
    n = max(depth.size, 1)
    counts = {"sensor_fraction": float(np.count_nonzero(have_s & ~dropped) / n),
              "filled_fraction": float(np.count_nonzero(filled) / n),
              "dropped_fraction": float(np.count_nonzero(dropped) / n)}
    return depth.astype(np.float32), conf, counts
