"""Tactile pads that are cameras looking at the gel (the paper's pads), read through OpenCV.

``deploy.hardware.tactile: camera`` with ``deploy.hardware.tactile_camera.sources`` naming a
UVC device index or a video path per pad (``{left: 2, right: 3}``). At start the adapter
discards ``warmup_frames`` frames of a live camera (auto exposure settles) and captures the
reference frame, which must be unloaded: start before the gripper touches anything. The first
``read`` returns that reference (the online tactile flow measures displacement from it), then
each later one the next frame, grey uint8 (H, W), stamped with the runner's clock on arrival.

A video path replays a recorded pad through the same path (the tests do). When it ends, the
last frame comes back with its old stamp, so the stale-observation check stops the run with
its typed reason rather than a crash.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from deploy.config import DeployParams, TactileCameraParams
from deploy.interfaces import HardwareError
from pipeline.recording.sources import SourceError, open_source


class TactileCamera:
    """The TactileSensor Protocol for one pad camera."""

    def __init__(self, pad: str, spec: int | str, *, width: int | None = None, height: int | None = None,
                 warmup_frames: int = 10, clock: Callable[[], float] = time.monotonic) -> None:
        self.pad, self.clock = pad, clock
        where = f"tactile pad {pad} (deploy.hardware.tactile_camera.sources.{pad})"
        try:
            self._source = open_source(pad, spec, grey=True, where=where)
        except SourceError as e:
            raise HardwareError(str(e)) from None
        try:
            for _ in range(warmup_frames if self._source.live else 0):
                self._source.read()
            first = self._source.read()
        except SourceError as e:
            self._source.close()
            raise HardwareError(str(e)) from None
        if first is None:
            self._source.close()
            raise HardwareError(f"{where}: {spec} has no frame")
        frame = first[1]
        if width is not None and height is not None and frame.shape[::-1] != (width, height):
            self._source.close()
            raise HardwareError(f"{where}: frames are {frame.shape[1]}x{frame.shape[0]}, the rig's pad is "
                                f"{width}x{height} (rig.json tactile_pads.{pad})")
        self.reference: np.ndarray = frame
        self._last: tuple[float, np.ndarray] | None = None

    @classmethod
    def from_params(cls, params: DeployParams | TactileCameraParams, *, pad: str, **kwargs: Any) -> "TactileCamera":
        p = params.hardware.tactile_camera if isinstance(params, DeployParams) else params
        if pad not in p.sources:
            raise HardwareError(f"deploy.hardware.tactile_camera.sources has no camera for pad {pad!r} "
                                f"(has: {', '.join(p.sources) or 'none'}); give its device index or a video path")
        return cls(pad, p.sources[pad], warmup_frames=p.warmup_frames, **kwargs)

    def read(self) -> tuple[float, np.ndarray]:
        if self._last is None:  # the reference, captured unloaded at start
            self._last = (self.clock(), self.reference)
            return self._last
        try:
            item = self._source.read()
        except SourceError as e:
            raise HardwareError(str(e)) from None
        if item is None:  # a replayed video ended: the old stamp lets the stale check stop the run
            return self._last
        self._last = (self.clock(), item[1])
        return self._last

    def close(self) -> None:
        self._source.close()
