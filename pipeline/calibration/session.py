"""One calibration run: read a folder of board images, solve, build the rig, judge the result.

Reads (docs/calibrate.md)::

    <dir>/views/<k>/<cam>.png    (or views/<cam>.mp4 / .mkv: frame k of each video is view k)
    <dir>/table/<cam>.png        the board lying on the table: sets the world frame
    <dir>/handeye/<k>/<cam>.png  optional: the board held by the robot, cameras fixed
    <dir>/handeye/poses.json     {"<k>": T_base_tcp 4x4} the robot's end-effector poses
    <dir>/truth.json             optional (simulated boards): the true rig, read only for figures

and returns a ``Calibration``: the Rig (cameras in the order found, T_world_robot_base when
hand-eye views exist), per camera and view reprojection errors, the hand-eye residual,
``problems`` naming every view that is off and by how much, and the figures of the
``ocra calibrate --json`` file (errors against truth only where truth exists).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from pipeline.calibration import solve
from pipeline.calibration.board import BoardDetector, Detection
from pipeline.calibration.config import CalibrateParams
from pipeline.formats import FormatError, Rig, TactilePad, rig_from_dict
from pipeline.geometry.camera import PinholeCamera
from pipeline.geometry.se3 import inverse, make_T, rotation_distance_deg
from pipeline.video import VideoError, read_video

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
VIDEO_SUFFIXES = (".mp4", ".mkv", ".avi", ".mov")


@dataclass
class Calibration:
    rig: Rig
    reprojection_px: dict[str, float]  # per camera, over its intrinsics views
    view_px: dict[str, dict[str, float]]  # camera -> view -> RMS px
    table_px: dict[str, float]
    stereo_px: dict[str, float]  # per non-reference camera, its stereo RMS
    hand_eye: solve.HandEye | None
    problems: list[str] = field(default_factory=list)  # views that are off: the result is doubtful
    notes: list[str] = field(default_factory=list)  # views not used (too few corners)
    figures: dict = field(default_factory=dict)


def _read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FormatError(f"{path}: cannot read the image (not a PNG/JPEG, or corrupt)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _video_frames(path: Path) -> list[np.ndarray]:
    try:
        return list(read_video(path))
    except VideoError as e:
        raise FormatError(str(e)) from None


def read_shots(folder: Path) -> dict[str, dict[str, np.ndarray]]:
    """{view: {camera: rgb}} of a views/ or handeye/ folder (subfolders per view, or one
    video per camera whose frame k is view k)."""
    shots: dict[str, dict[str, np.ndarray]] = {}
    for video in sorted(p for p in folder.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES):
        for k, frame in enumerate(_video_frames(video)):
            shots.setdefault(f"{k:03d}", {})[video.stem] = frame
    for view in sorted(p for p in folder.iterdir() if p.is_dir()):
        for img in sorted(view.iterdir()):
            if img.suffix.lower() in IMAGE_SUFFIXES:
                shots.setdefault(view.name, {})[img.stem] = _read_rgb(img)
    return shots


def _detect_all(detector: BoardDetector, shots: dict[str, dict[str, np.ndarray]]) -> dict[str, dict[str, Detection]]:
    """camera -> view -> detection."""
    out: dict[str, dict[str, Detection]] = {}
    for view, by_cam in shots.items():
        for cam, img in by_cam.items():
            out.setdefault(cam, {})[view] = detector.detect(img)
    return out


def _image_sizes(shots: dict[str, dict[str, np.ndarray]]) -> dict[str, tuple[int, int]]:
    sizes: dict[str, tuple[int, int]] = {}
    for view, by_cam in shots.items():
        for cam, img in by_cam.items():
            size = (img.shape[1], img.shape[0])
            if sizes.setdefault(cam, size) != size:
                raise FormatError(f"view {view}, camera {cam}: image is {size[0]}x{size[1]}, "
                                  f"earlier views were {sizes[cam][0]}x{sizes[cam][1]}: one camera, one size")
    return sizes


def T_board_world(params: CalibrateParams) -> np.ndarray:
    """The world frame in the table board's frame: origin at ``table_origin_m`` before the
    board's origin corner, x along the board's x, z up out of the table (y = board -y)."""
    return inverse(make_T(np.diag([1.0, -1.0, -1.0]), params.table_origin_m))


def calibrate(folder: str | Path, params: CalibrateParams, previous: Rig | None = None) -> Calibration:
    """Calibrate the rig from a calibration folder; ``previous`` keeps its tactile pads."""
    folder = Path(folder)
    for sub in ("views", "table"):
        if not (folder / sub).is_dir():
            raise FormatError(f"{folder / sub}: missing (a calibration folder has views/ and table/; "
                              "see docs/calibrate.md)")
    detector = BoardDetector(params.board)
    shots = read_shots(folder / "views")
    sizes = _image_sizes(shots)
    dets = _detect_all(detector, shots)
    cams = sorted(dets)
    intr = {c: solve.intrinsics(c, dets[c], sizes[c], params.distortion) for c in cams}
    used = {c: {**dets[c], **intr[c].used} for c in cams}  # outlier corners left out from here on
    ref = cams[0]
    T_cam_ref, stereo_px = {ref: np.eye(4)}, {}
    for c in cams[1:]:
        T_cam_ref[c], stereo_px[c] = solve.relative_pose(ref, c, used[ref], used[c], intr)
    table = {c: detector.detect(_read_rgb(p)) for c in cams
             for p in [_find_image(folder / "table", c)] if p is not None}
    T_world_cam, table_px = solve.world_from_table(table, T_cam_ref, intr, T_board_world(params))
    he = None
    if (folder / "handeye").is_dir():
        poses = _read_poses(folder / "handeye" / "poses.json")
        he_dets = _detect_all(detector, read_shots(folder / "handeye"))
        by_view: dict[str, dict[str, Detection]] = {}
        for c, views in he_dets.items():
            if c in T_world_cam:
                for v, d in views.items():
                    by_view.setdefault(v, {})[c] = d
        he = solve.hand_eye(by_view, poses, T_world_cam, intr)
    cameras = {c: PinholeCamera(sizes[c][0], sizes[c][1], intr[c].K, intr[c].dist, _orthonormal(T_world_cam[c]))
               for c in cams}
    pads: dict[str, TactilePad] = dict(previous.tactile_pads) if previous is not None else {}
    base = _orthonormal(he.T_world_base) if he is not None else (
        previous.T_world_robot_base if previous is not None else None)
    cal = Calibration(rig=Rig(cameras=cameras, tactile_pads=pads, T_world_robot_base=base),
                      reprojection_px={c: intr[c].rms_px for c in cams},
                      view_px={c: intr[c].view_px for c in cams}, table_px=table_px,
                      stereo_px=stereo_px, hand_eye=he)
    cal.problems = judge(cal, params)
    cal.notes = [f"views/{v} {c}: {len(d)} board corners found (< {solve.MIN_CORNERS}), view not used"
                 for c, views in dets.items() for v, d in sorted(views.items()) if len(d) < solve.MIN_CORNERS]
    cal.notes += [f"views/{v} {c}: {n} corner(s) reprojecting > {solve.OUTLIER_FACTOR:g}x the median error left out"
                  for c in cams for v, n in sorted(intr[c].rejected.items())]
    truth = folder / "truth.json"
    cal.figures = figures(cal, json.loads(truth.read_text()) if truth.is_file() else None)
    return cal


def _orthonormal(T: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(T[:3, :3])
    return make_T(U @ Vt, T[:3, 3])


def _find_image(folder: Path, camera: str) -> Path | None:
    for suffix in IMAGE_SUFFIXES:
        if (folder / f"{camera}{suffix}").is_file():
            return folder / f"{camera}{suffix}"
    return None


def _read_poses(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise FormatError(f"{path}: missing (the robot's T_base_tcp for every hand-eye view)")
    try:
        raw = json.loads(path.read_text())
        poses = {str(k): np.asarray(v, np.float64) for k, v in raw.items()}
    except (json.JSONDecodeError, AttributeError, ValueError, TypeError) as e:
        raise FormatError(f"{path}: expected {{view: 4x4 T_base_tcp}} ({e})") from None
    for k, T in poses.items():
        if T.shape != (4, 4):
            raise FormatError(f"{path}: view {k}: expected a 4x4 matrix, got shape {T.shape}")
    return poses


def judge(cal: Calibration, params: CalibrateParams) -> list[str]:
    """One line per view that is off: which view, which camera, by how much, what to do."""
    out = []
    for c in cal.view_px:
        for v, px in sorted(cal.view_px[c].items()):
            if px > params.max_view_px:
                out.append(f"views/{v} {c}: reprojection {px:.2f} px RMS > {params.max_view_px} px "
                           "(blurred or misdetected board: retake or remove the view)")
    for c, px in cal.table_px.items():
        if px > params.max_view_px:
            out.append(f"table {c}: reprojection {px:.2f} px RMS > {params.max_view_px} px "
                       "(board not flat or misdetected: retake it)")
    if cal.hand_eye is not None:
        he = cal.hand_eye
        for v in sorted(he.view_rot_deg):
            r, t = he.view_rot_deg[v], he.view_trans_mm[v]
            if r > params.max_handeye_rot_deg or t > params.max_handeye_trans_mm:
                out.append(f"handeye/{v}: board {r:.2f} deg / {t:.1f} mm from where the robot's pose puts it "
                           f"(limits {params.max_handeye_rot_deg} deg / {params.max_handeye_trans_mm} mm): "
                           "a wrong pose in poses.json, or the board slipped in the gripper")
    return out


def figures(cal: Calibration, truth: dict | None) -> dict:
    """The `ocra calibrate --json` figures; errors against truth where truth exists."""
    out: dict = {"reprojection_px": {c: round(v, 4) for c, v in cal.reprojection_px.items()},
                 "table_px": {c: round(v, 4) for c, v in cal.table_px.items()},
                 "stereo_px": {c: round(v, 4) for c, v in cal.stereo_px.items()}}
    if cal.hand_eye is not None:
        out["handeye_residual_deg"] = round(cal.hand_eye.rot_residual_deg, 4)
        out["handeye_residual_mm"] = round(cal.hand_eye.trans_residual_mm, 3)
        out["handeye_px"] = round(cal.hand_eye.rms_px, 4)
    if truth is None:
        return out
    true_rig = rig_from_dict(truth, "truth.json")
    focal, pp, rot, trans = [], [], [], []
    for c, cam in cal.rig.cameras.items():
        t = true_rig.cameras[c]
        focal += [abs(cam.fx / t.fx - 1) * 100, abs(cam.fy / t.fy - 1) * 100]
        pp.append(float(np.hypot(cam.cx - t.cx, cam.cy - t.cy)))
        rot.append(float(rotation_distance_deg(cam.T_world_cam, t.T_world_cam)))
        trans.append(float(np.linalg.norm(cam.T_world_cam[:3, 3] - t.T_world_cam[:3, 3]) * 1000))
    out.update(focal_err_pct=round(max(focal), 4), principal_point_err_px=round(max(pp), 4),
               extrinsic_rot_err_deg=round(max(rot), 4), extrinsic_trans_err_mm=round(max(trans), 3))
    if cal.rig.T_world_robot_base is not None and true_rig.T_world_robot_base is not None and cal.hand_eye:
        est, tb = cal.rig.T_world_robot_base, true_rig.T_world_robot_base
        out["handeye_rot_err_deg"] = round(float(rotation_distance_deg(est, tb)), 4)
        out["handeye_trans_err_mm"] = round(float(np.linalg.norm(est[:3, 3] - tb[:3, 3]) * 1000), 3)
    return out
