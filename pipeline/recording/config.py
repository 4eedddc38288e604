"""The ``record`` section of params.yaml (``ocra record TASK_DIR``)::

    record:
      cameras: {cam0: "realsense:123456789012", cam1: "realsense:210987654321"}
      pads: {left: 2, right: 3}          # UVC device indices (or "uvc:2", or video file paths)
      seconds: 20                        # stop after this long (Ctrl-C stops earlier)
      realsense: {width: 640, height: 480, fps: 30}
      preview: auto                      # auto: a window where a display exists | off

Camera and pad names are rig.json's (``cameras``, ``tactile_pads``): every camera of the rig
needs a source, and the frames must have the rig's sizes (calibrate at the recording size).
A source is ``realsense:<serial>``, a UVC device index (``2`` or ``uvc:2``), or a path to a
video file or an image sequence (``pad/%06d.png``); files are how recordings are replayed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section
from pipeline.recording.sources import parse_spec


@dataclass(frozen=True)
class RealsenseStream:
    width: int = 640
    height: int = 480
    fps: int = 30


@section("record")
@dataclass(frozen=True)
class RecordParams:
    cameras: dict[str, int | str] = field(default_factory=dict)
    pads: dict[str, int | str] = field(default_factory=dict)
    seconds: float = 20.0
    realsense: RealsenseStream = field(default_factory=RealsenseStream)
    preview: Literal["auto", "off"] = "auto"
    # an episode frame whose nearest frame of some stream is further than this fraction of the
    # reference stream's period is reported as late
    late_fraction: float = 0.5

    def __post_init__(self) -> None:
        if self.seconds <= 0:
            raise ValueError(f"seconds: must be > 0, got {self.seconds}")
        if not 0 < self.late_fraction <= 1:
            raise ValueError(f"late_fraction: expected (0, 1], got {self.late_fraction}")
        clash = set(self.cameras) & set(self.pads)
        if clash:
            raise ValueError(f"cameras and pads share the name(s) {sorted(clash)}: name each stream once")
        for group, streams in (("cameras", self.cameras), ("pads", self.pads)):
            for name, spec in streams.items():
                try:
                    parse_spec(spec)
                except ValueError:
                    raise ValueError(f"{group}.{name}: {spec!r} is not realsense:<serial>, "
                                     "a device index or a path") from None
