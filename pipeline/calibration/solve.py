"""Calibration maths on detected board corners: intrinsics, rig extrinsics, hand-eye.

Inputs are ``Detection``s (board corner ids, pixels, board points) keyed by view and camera.

- ``intrinsics``: K and distortion per camera (``cv2.calibrateCamera``), with the RMS
  reprojection error of every view so a bad view can be named.
- ``rig_extrinsics``: each camera's pose relative to the first (``cv2.stereoCalibrate`` on the
  views both saw, intrinsics fixed), then the world frame from the board lying on the table,
  solved over all cameras at once (least squares on the reprojection error).
- ``hand_eye``: the robot base in the world from the board held by the robot (eye-to-hand:
  cameras fixed), initialised by ``cv2.calibrateHandEye`` and refined jointly over every camera
  and view; the residual is the spread of the per-view board poses about the solution.

Poses are 4x4 ``T_a_b``; metres; the board frame is OpenCV's (pipeline/calibration/board.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from pipeline.calibration.board import Detection
from pipeline.geometry.se3 import inverse, make_T, rotation_distance_deg, so3_exp, so3_log

MIN_CORNERS = 6  # fewer and a view's pose is poorly constrained (and calibrateCamera may fail)
# a corner reprojecting worse than this many times the median corner error (and than the floor)
# after the first solve is left out of the second
OUTLIER_FACTOR = 5.0
OUTLIER_FLOOR_PX = 0.5
DISTORTION_FLAGS = {
    "none": cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "radial2": cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST,
    "standard": cv2.CALIB_FIX_K3,
    "full": 0,
}


class CalibrationError(ValueError):
    """Too few usable views or corners; the message names the camera or view and what to do."""


@dataclass
class Intrinsics:
    K: np.ndarray
    dist: np.ndarray
    rms_px: float
    view_px: dict[str, float]  # RMS reprojection error per view
    T_cam_board: dict[str, np.ndarray]  # per view
    used: dict[str, Detection]  # the corners solved with, per view
    rejected: dict[str, int]  # view -> corners left out as outliers


@dataclass
class HandEye:
    T_world_base: np.ndarray
    T_tcp_board: np.ndarray
    rms_px: float
    view_px: dict[str, float]
    view_rot_deg: dict[str, float]  # per view: measured board pose vs the solution's prediction
    view_trans_mm: dict[str, float]
    rot_residual_deg: float = field(init=False)
    trans_residual_mm: float = field(init=False)

    def __post_init__(self) -> None:
        self.rot_residual_deg = float(np.sqrt(np.mean(np.square(list(self.view_rot_deg.values())))))
        self.trans_residual_mm = float(np.sqrt(np.mean(np.square(list(self.view_trans_mm.values())))))


def _pose(rvec, tvec) -> np.ndarray:
    return make_T(so3_exp(np.ravel(rvec)), np.ravel(tvec))


def _vec(T: np.ndarray) -> np.ndarray:
    return np.concatenate([so3_log(T[:3, :3]), T[:3, 3]])


def _unvec(x: np.ndarray) -> np.ndarray:
    return make_T(so3_exp(x[:3]), x[3:6])


def _project(T_cam_board: np.ndarray, det: Detection, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    rvec = so3_log(T_cam_board[:3, :3])
    uv, _ = cv2.projectPoints(det.board_points, rvec, T_cam_board[:3, 3], K, dist)
    return uv.reshape(-1, 2) - det.image_points


def _rms(residual: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(residual.reshape(-1, 2) ** 2, axis=1))))


def usable(dets: dict[str, Detection]) -> dict[str, Detection]:
    return {v: d for v, d in dets.items() if len(d) >= MIN_CORNERS}


def _calibrate_camera(good: dict[str, Detection], size: tuple[int, int], distortion: str):
    views = sorted(good)
    w, h = size
    f0 = 0.9 * max(w, h)
    K0 = np.array([[f0, 0, (w - 1) / 2], [0, f0, (h - 1) / 2], [0, 0, 1]])
    flags = DISTORTION_FLAGS[distortion] | cv2.CALIB_USE_INTRINSIC_GUESS
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 200, 1e-12)
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(
        [good[v].board_points.astype(np.float32) for v in views],
        [good[v].image_points.astype(np.float32) for v in views], (w, h), K0, np.zeros(5), flags=flags, criteria=crit)
    return float(rms), K, np.ravel(dist)[:5], {v: _pose(r, t) for v, r, t in zip(views, rvecs, tvecs)}


def _keep(det: Detection, mask: np.ndarray) -> Detection:
    return Detection(det.ids[mask], det.image_points[mask], det.board_points[mask])


def intrinsics(camera: str, dets: dict[str, Detection], size: tuple[int, int],
               distortion: str = "radial2") -> Intrinsics:
    """K and distortion of one camera from its views (``size`` = (width, height)).

    Solved twice: corners that reproject far worse than the rest after the first solve (a
    misdetected or badly refined corner; one in a few hundred at 224x224, and it moved the
    focal length by 2 % when kept) are left out of the second and counted in ``rejected``."""
    good = usable(dets)
    if len(good) < 3:
        raise CalibrationError(
            f"camera {camera}: {len(good)} view(s) show >= {MIN_CORNERS} board corners, need at least 3 "
            f"(views seen: {', '.join(f'{v}={len(d)}' for v, d in dets.items()) or 'none'}); "
            "take more images with the whole board in view, tilted differently")
    rms, K, dist, poses = _calibrate_camera(good, size, distortion)
    errors = {v: np.linalg.norm(_project(poses[v], good[v], K, dist).reshape(-1, 2), axis=1) for v in good}
    limit = max(OUTLIER_FACTOR * float(np.median(np.concatenate(list(errors.values())))), OUTLIER_FLOOR_PX)
    kept = {v: _keep(good[v], errors[v] <= limit) for v in good}
    rejected = {v: int(np.sum(errors[v] > limit)) for v in good if np.any(errors[v] > limit)}
    if rejected:
        kept = usable(kept)
        if len(kept) >= 3:
            rms, K, dist, poses = _calibrate_camera(kept, size, distortion)
        else:
            kept, rejected = good, {}
    view_px = {v: _rms(_project(poses[v], kept[v], K, dist)) for v in kept}
    return Intrinsics(K=K, dist=dist, rms_px=rms, view_px=view_px, T_cam_board=poses, used=kept,
                      rejected=rejected)


def board_pose(det: Detection, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    ok, rvec, tvec = cv2.solvePnP(det.board_points, det.image_points, K, dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationError("solvePnP failed on a view with enough corners")
    return _pose(rvec, tvec)


def relative_pose(ref: str, cam: str, dets_ref: dict[str, Detection], dets_cam: dict[str, Detection],
                  intr: dict[str, Intrinsics]) -> tuple[np.ndarray, float]:
    """T_cam_ref (maps reference-camera coordinates into ``cam``) and its RMS px, from the
    views both cameras saw (corners common to both)."""
    obj, img_a, img_b = [], [], []
    for v in sorted(set(usable(dets_ref)) & set(usable(dets_cam))):
        a, b = dets_ref[v], dets_cam[v]
        common, ia, ib = np.intersect1d(a.ids, b.ids, return_indices=True)
        if len(common) >= MIN_CORNERS:
            obj.append(a.board_points[ia].astype(np.float32))
            img_a.append(a.image_points[ia].astype(np.float32))
            img_b.append(b.image_points[ib].astype(np.float32))
    if len(obj) < 2:
        raise CalibrationError(
            f"cameras {ref} and {cam}: {len(obj)} view(s) where both see >= {MIN_CORNERS} of the same "
            "corners, need at least 2: hold the board where both cameras see it")
    ia, ib = intr[ref], intr[cam]
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 200, 1e-12)
    res = cv2.stereoCalibrate(obj, img_a, img_b, ia.K, ia.dist, ib.K, ib.dist, (1, 1),
                              flags=cv2.CALIB_FIX_INTRINSIC, criteria=crit)
    rms, R, t = res[0], res[5], res[6]
    return make_T(R, np.ravel(t)), float(rms)


def _world_residuals(x, T_cam_ref: dict, dets: dict, intr: dict) -> np.ndarray:
    T_ref_world = _unvec(x)
    return np.concatenate([_project(T_cam_ref[c] @ T_ref_world, d, intr[c].K, intr[c].dist).ravel()
                           for c, d in dets.items()])


def world_from_table(table: dict[str, Detection], T_cam_ref: dict[str, np.ndarray],
                     intr: dict[str, Intrinsics], T_board_world: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """T_world_cam per camera from the board lying on the table, every camera at once.

    ``T_cam_ref``: each camera's pose relative to the reference camera (identity for it);
    ``T_board_world``: where the world frame sits in the table board's frame. Returns the
    poses and each camera's RMS reprojection error on the table image."""
    seen = {c: d for c, d in table.items() if len(d) >= MIN_CORNERS}
    if not seen:
        raise CalibrationError(
            f"table: no camera sees >= {MIN_CORNERS} corners of the board lying on the table "
            f"(seen: {', '.join(f'{c}={len(d)}' for c, d in table.items())}); put it where the cameras see it")
    c0 = max(seen, key=lambda c: len(seen[c]))
    T_ref_board = inverse(T_cam_ref[c0]) @ board_pose(seen[c0], intr[c0].K, intr[c0].dist)
    sol = least_squares(_world_residuals, _vec(T_ref_board), args=(T_cam_ref, seen, intr), method="lm")
    T_ref_world = _unvec(sol.x) @ T_board_world
    err = {c: _rms(_project(T_cam_ref[c] @ _unvec(sol.x), d, intr[c].K, intr[c].dist)) for c, d in seen.items()}
    return {c: inverse(T_cam_ref[c] @ T_ref_world) for c in T_cam_ref}, err


def _handeye_residuals(x, T_base_tcp: dict, dets: dict, T_cam_world: dict, intr: dict) -> np.ndarray:
    T_world_base, T_tcp_board = _unvec(x[:6]), _unvec(x[6:])
    out = []
    for v, by_cam in dets.items():
        T_world_board = T_world_base @ T_base_tcp[v] @ T_tcp_board
        for c, d in by_cam.items():
            out.append(_project(T_cam_world[c] @ T_world_board, d, intr[c].K, intr[c].dist).ravel())
    return np.concatenate(out)


def hand_eye(dets: dict[str, dict[str, Detection]], T_base_tcp: dict[str, np.ndarray],
             T_world_cam: dict[str, np.ndarray], intr: dict[str, Intrinsics]) -> HandEye:
    """The robot base in the world from views of the board held by the robot (eye-to-hand).

    ``dets[view][camera]``; ``T_base_tcp[view]``: the robot's own end-effector pose then."""
    views = {v: {c: d for c, d in by_cam.items() if len(d) >= MIN_CORNERS}
             for v, by_cam in dets.items() if v in T_base_tcp}
    views = {v: by_cam for v, by_cam in views.items() if by_cam}
    missing = sorted(set(dets) - set(T_base_tcp))
    if missing:
        raise CalibrationError(f"handeye: no end-effector pose for view(s) {', '.join(missing)} in poses.json")
    if len(views) < 3:
        raise CalibrationError(
            f"handeye: {len(views)} view(s) where a camera sees >= {MIN_CORNERS} corners, need at least 3 "
            "(move the robot through more, differently rotated poses)")
    # per view, the board in the world from the camera that sees the most corners
    T_world_board = {}
    for v, by_cam in views.items():
        c = max(by_cam, key=lambda c: len(by_cam[c]))
        T_world_board[v] = T_world_cam[c] @ board_pose(by_cam[c], intr[c].K, intr[c].dist)
    order = sorted(views)
    # eye-to-hand through OpenCV's eye-in-hand solver: pass base->gripper for gripper->base;
    # the "camera" is the world frame, so the result is T_base_world
    inv_tcp = [inverse(T_base_tcp[v]) for v in order]
    R_bw, t_bw = cv2.calibrateHandEye([T[:3, :3] for T in inv_tcp], [T[:3, 3] for T in inv_tcp],
                                      [T_world_board[v][:3, :3] for v in order],
                                      [T_world_board[v][:3, 3] for v in order], method=cv2.CALIB_HAND_EYE_PARK)
    T_world_base0 = inverse(make_T(R_bw, np.ravel(t_bw)))
    T_tcp_board0 = inverse(T_base_tcp[order[0]]) @ inverse(T_world_base0) @ T_world_board[order[0]]
    T_cam_world = {c: inverse(T) for c, T in T_world_cam.items()}
    sol = least_squares(_handeye_residuals, np.concatenate([_vec(T_world_base0), _vec(T_tcp_board0)]),
                        args=(T_base_tcp, views, T_cam_world, intr), method="trf", loss="huber", f_scale=1.0)  # robust: one wrong pose must stand out, not spread
    T_world_base, T_tcp_board = _unvec(sol.x[:6]), _unvec(sol.x[6:])
    view_px, rot, trans = {}, {}, {}
    for v in order:
        pred = T_world_base @ T_base_tcp[v] @ T_tcp_board
        view_px[v] = max(_rms(_project(T_cam_world[c] @ pred, d, intr[c].K, intr[c].dist))
                         for c, d in views[v].items())
        rot[v] = float(rotation_distance_deg(pred, T_world_board[v]))
        trans[v] = float(np.linalg.norm(pred[:3, 3] - T_world_board[v][:3, 3]) * 1000)
    return HandEye(T_world_base=T_world_base, T_tcp_board=T_tcp_board, rms_px=_rms(sol.fun),
                   view_px=view_px, view_rot_deg=rot, view_trans_mm=trans)
