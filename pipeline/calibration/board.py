"""The ChArUco board: geometry, printable image and corner detection.

Board frame (OpenCV's): origin at the board's outer top-left corner, x along the columns,
y along the rows, z into the board (away from a viewer of the printed face); metres. A
corner id indexes ``chessboard_corners`` (the (squares_x-1) * (squares_y-1) inner corners,
row by row).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# The ArUco dictionaries a board may use (4x4 bits: large cells, readable on small images).
DICTIONARIES = {"4x4_50": cv2.aruco.DICT_4X4_50, "4x4_100": cv2.aruco.DICT_4X4_100,
                "5x5_50": cv2.aruco.DICT_5X5_50, "5x5_100": cv2.aruco.DICT_5X5_100,
                "6x6_50": cv2.aruco.DICT_6X6_50}
_SUBPIX_HALF_WINDOW = 3
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: ``squares_x`` x ``squares_y`` squares of ``square_m``, markers of
    ``marker_m`` (printed size: measure it after printing, the scale of everything follows)."""

    squares_x: int = 5
    squares_y: int = 4
    square_m: float = 0.07
    marker_m: float = 0.052
    dictionary: str = "4x4_50"

    def __post_init__(self) -> None:
        if self.squares_x < 3 or self.squares_y < 3:
            raise ValueError(f"board: needs at least 3x3 squares, got {self.squares_x}x{self.squares_y}")
        if not 0 < self.marker_m < self.square_m:
            raise ValueError(f"board.marker_m: must be in (0, square_m={self.square_m}), got {self.marker_m}")
        if self.dictionary not in DICTIONARIES:
            raise ValueError(f"board.dictionary: {self.dictionary!r} is not one of {', '.join(DICTIONARIES)}")

    @property
    def size_m(self) -> tuple[float, float]:
        """(width along x, height along y) of the whole board, metres."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(DICTIONARIES[self.dictionary])
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, d)

    def corners_board(self) -> np.ndarray:
        """(N, 3) inner corners in the board frame, index = corner id."""
        return np.asarray(self.cv_board().getChessboardCorners(), np.float64).reshape(-1, 3)

    def image(self, px_per_square: int = 200) -> np.ndarray:
        """The printable board, uint8 grey, exactly ``squares * px_per_square`` pixels, no margin."""
        w, h = self.squares_x * px_per_square, self.squares_y * px_per_square
        return self.cv_board().generateImage((w, h), marginSize=0, borderBits=1)


@dataclass(frozen=True)
class Detection:
    """Board corners found in one image: ids, pixel positions (N, 2) and board points (N, 3)."""

    ids: np.ndarray
    image_points: np.ndarray
    board_points: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


class BoardDetector:
    """Finds a board's ChArUco corners (sub-pixel) in RGB or grey images."""

    def __init__(self, spec: BoardSpec) -> None:
        self.spec = spec
        self._corners = spec.corners_board()
        params = cv2.aruco.DetectorParameters()
        # small images: markers of ~10 px must still be found; refine corners to sub-pixel
        params.minMarkerPerimeterRate = 0.01
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        charuco = cv2.aruco.CharucoParameters()
        charuco.minMarkers = 1
        self._detector = cv2.aruco.CharucoDetector(spec.cv_board(), charuco, params)

    def detect(self, image: np.ndarray) -> Detection:
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        corners, ids, _, _ = self._detector.detectBoard(np.ascontiguousarray(grey))
        if ids is None or len(ids) == 0:
            return Detection(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 3)))
        ids = ids.reshape(-1).astype(np.int64)
        # The detector's own refinement leaves 1-3 px errors on small, foreshortened boards
        # (224x224); a 7x7 window on the saddle itself brings them to ~0.3 px (measured on
        # rendered boards against the true projection).
        pts = corners.reshape(-1, 1, 2).astype(np.float32)
        cv2.cornerSubPix(grey, pts, (_SUBPIX_HALF_WINDOW, _SUBPIX_HALF_WINDOW), (-1, -1), _SUBPIX_CRITERIA)
        return Detection(ids, pts.reshape(-1, 2).astype(np.float64), self._corners[ids])
