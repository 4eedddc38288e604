"""Frame sources for the recorder and the pad adapter: one stream of (timestamp, frame).

A source spec (params ``record.cameras.<name>`` / ``record.pads.<name>``) is one of

- ``realsense:<serial>``: an Intel RealSense colour stream (pyrealsense2; arrival timestamps);
- an integer, or ``uvc:<index>``: a UVC camera through OpenCV (arrival timestamps);
- a path: a video file or an image sequence (``frames/%06d.png``); its timestamps are
  frame index / the file's frame rate, and it ends (``read`` returns None) at its last frame.

``read()`` blocks until the next frame and returns ``(t_s, frame)``: RGB (H, W, 3) uint8, or
grey (H, W) for ``grey=True`` (tactile pads). ``open_source`` fails at once, naming the device
or file and what to check, so a recording never starts with a stream missing.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np


class SourceError(RuntimeError):
    """A source cannot be opened or read; the message names it and what to check."""


class FrameSource(Protocol):
    name: str
    fps: float  # nominal frame rate
    live: bool  # a device (frames arrive in real time) rather than a file

    def read(self) -> tuple[float, np.ndarray] | None: ...

    def close(self) -> None: ...


def _convert(bgr: np.ndarray, grey: bool) -> np.ndarray:
    if grey:
        return bgr if bgr.ndim == 2 else cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB) if bgr.ndim == 3 else cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGB)


class OpenCVSource:
    """A UVC device (by index) or a video / image-sequence file (by path) through OpenCV."""

    def __init__(self, name: str, spec: int | str, *, grey: bool = False, fps: float | None = None,
                 where: str = "") -> None:
        self.name, self.grey = name, grey
        self.live = isinstance(spec, int)
        what = f"{where or name}: " if (where or name) else ""
        if not self.live and "%" not in str(spec) and not Path(spec).is_file():
            raise SourceError(f"{what}no such video file {spec}")
        self._cap = cv2.VideoCapture(spec)
        if not self._cap.isOpened():
            kind = f"video device {spec} (is it connected? `v4l2-ctl --list-devices`)" if self.live else f"video {spec}"
            raise SourceError(f"{what}cannot open {kind}")
        own = self._cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps or (own if own and own > 0 else 30.0))
        self._index = 0
        self.spec = spec

    def read(self) -> tuple[float, np.ndarray] | None:
        ok, frame = self._cap.read()
        if not ok:
            if self.live:
                raise SourceError(f"{self.name}: video device {self.spec} stopped delivering frames")
            return None
        t = time.monotonic() if self.live else self._index / self.fps
        self._index += 1
        return t, _convert(frame, self.grey)

    def close(self) -> None:
        self._cap.release()


class RealSenseSource:
    """An Intel RealSense colour stream by serial, stamped on arrival with ``time.monotonic()``
    (one clock for every live stream: each device's own clock starts at its own zero)."""

    def __init__(self, name: str, serial: str, *, width: int = 640, height: int = 480, fps: int = 30,
                 grey: bool = False, where: str = "") -> None:
        try:
            import pyrealsense2 as rs  # noqa: PLC0415 (lazy: only RealSense recordings need it)
        except ImportError as e:
            raise SourceError(f"{where or name}: RealSense serial {serial} needs pyrealsense2 "
                              f"(pip install pyrealsense2) ({e})") from None
        self.name, self.grey, self.live, self.fps = name, grey, True, float(fps)
        ctx = rs.context()
        found = [d.get_info(rs.camera_info.serial_number) for d in ctx.query_devices()]
        if serial not in found:
            raise SourceError(f"{where or name}: no RealSense with serial {serial} "
                              f"(connected: {', '.join(found) or 'none'}); check the USB 3 cable")
        config = rs.config()
        config.enable_device(serial)
        config.enable_stream(rs.stream.color, width, height, rs.format.bgr8, fps)
        self._pipe = rs.pipeline(ctx)
        self._pipe.start(config)
        self._last_number = None

    def read(self) -> tuple[float, np.ndarray] | None:
        while True:
            frames = self._pipe.wait_for_frames(1000)
            color = frames.get_color_frame()
            if color.get_frame_number() != self._last_number:  # never hand out a frame twice
                self._last_number = color.get_frame_number()
                return time.monotonic(), _convert(np.asanyarray(color.get_data()).copy(), self.grey)

    def close(self) -> None:
        self._pipe.stop()


def parse_spec(spec: int | str) -> tuple[str, int | str]:
    """('realsense', serial) | ('uvc', index) | ('file', path) from a params value."""
    if isinstance(spec, int) and not isinstance(spec, bool):
        return "uvc", spec
    s = str(spec).strip()
    if s.startswith("realsense:"):
        return "realsense", s.split(":", 1)[1]
    if s.startswith("uvc:"):
        return "uvc", int(s.split(":", 1)[1])
    if s.isdigit():
        return "uvc", int(s)
    return "file", os.path.expanduser(s)


def open_source(name: str, spec: int | str, *, grey: bool = False, where: str = "",
                realsense_size: tuple[int, int, int] = (640, 480, 30)) -> FrameSource:
    kind, value = parse_spec(spec)
    if kind == "realsense":
        w, h, fps = realsense_size
        return RealSenseSource(name, str(value), width=w, height=h, fps=fps, grey=grey, where=where)
    return OpenCVSource(name, value, grey=grey, where=where)
