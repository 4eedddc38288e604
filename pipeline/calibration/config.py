"""The ``calibrate`` section of params.yaml (``ocra calibrate``)::

    calibrate:
      board: {squares_x: 7, squares_y: 5, square_m: 0.06, marker_m: 0.045, dictionary: 4x4_50}
      distortion: radial2          # none | radial2 (k1, k2) | standard (k1, k2, p1, p2) | full
      table_origin_m: [0, 0, 0]    # the table board's origin corner in the world frame
      max_view_px: 1.0             # a view reprojecting worse is named as off
      max_handeye_rot_deg: 2.0     # a hand-eye view further from the solution is named as off
      max_handeye_trans_mm: 10.0

The world frame is set by the board lying on the table: x along the board's x (its columns),
z up out of the table, origin ``table_origin_m`` from the board's origin corner. Measure the
board's printed square and marker sizes after printing: every length follows from them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.calibration.board import BoardSpec
from pipeline.config import section


def _default_board() -> BoardSpec:
    return BoardSpec(squares_x=7, squares_y=5, square_m=0.06, marker_m=0.045)


@section("calibrate")
@dataclass(frozen=True)
class CalibrateParams:
    board: BoardSpec = field(default_factory=_default_board)
    distortion: Literal["none", "radial2", "standard", "full"] = "radial2"
    table_origin_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_view_px: float = 1.0
    max_handeye_rot_deg: float = 2.0
    max_handeye_trans_mm: float = 10.0

    def __post_init__(self) -> None:
        for name in ("max_view_px", "max_handeye_rot_deg", "max_handeye_trans_mm"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)}")
