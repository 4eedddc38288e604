"""Checks a raw task folder or one episode against the format; reads, never writes.

Every problem is reported as one line naming the file, the field or frame, and what to do,
and all problems are collected (not only the first) so a user fixes a recording in one pass.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.formats import (
    TIMESTAMPS_FILE,
    TIMESTAMPS_SCHEMA,
    TRUTH_SCHEMA,
    Episode,
    FormatError,
    Rig,
    list_episodes,
    read_meta,
    read_rig,
)
from pipeline.video import VideoError, probe_frame_count


@dataclass
class Report:
    checked_episodes: int = 0
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems


def locate(path: str | Path) -> tuple[Path, list[str] | None]:
    """(task_dir, episode ids or None for all) for a task folder or one episode folder."""
    path = Path(path)
    if (path / "meta.json").exists() or path.parent.name == "episodes":
        return path.parent.parent, [path.name]
    return path, None


def validate(path: str | Path) -> Report:
    report = Report()
    path = Path(path)
    if not path.exists():
        report.problems.append(f"{path}: no such file or folder")
        return report
    task_dir, only = locate(path)
    try:
        rig = read_rig(task_dir)
    except FormatError as e:
        report.problems.append(str(e))
        rig = None
    try:
        episodes = list_episodes(task_dir)
    except FormatError as e:
        report.problems.append(str(e))
        return report
    if only is not None:
        episodes = [ep for ep in episodes if ep.episode_id in only]
    if not episodes:
        report.problems.append(f"{task_dir / 'episodes'}: no episode folders")
    for ep in episodes:
        report.checked_episodes += 1
        validate_episode(ep, rig, report)
    return report


def validate_episode(ep: Episode, rig: Rig | None, report: Report) -> None:
    try:
        meta = read_meta(ep.dir)
    except FormatError as e:
        report.problems.append(str(e))
        return
    if meta.task != ep.task_dir.name:
        report.warnings.append(
            f"{ep.dir / 'meta.json'}: task '{meta.task}' differs from the folder name '{ep.task_dir.name}'"
        )
    if rig is None:
        return
    if (ep.dir / "rig.json").is_file():  # the episode's own calibration: the task's names, its own poses
        try:
            rig = ep.rig()
        except FormatError as e:
            report.problems.append(str(e))
            return
    counts = {}
    for cam_name, cam in rig.cameras.items():
        vp = ep.video_path(cam_name)
        if not vp.is_file():
            report.problems.append(f"{vp}: missing video for camera '{cam_name}' named in rig.json")
            continue
        try:
            counts[cam_name] = probe_frame_count(vp)
            _check_video_size(vp, cam.width, cam.height, report)
        except VideoError as e:
            report.problems.append(str(e))
    for cam_name, n in counts.items():
        if n != meta.n_frames:
            report.problems.append(
                f"{ep.video_path(cam_name)}: {n} frames, but meta.json n_frames={meta.n_frames} "
                f"(frame {min(n, meta.n_frames)} onward is missing or extra; other cameras: "
                + ", ".join(f"{c}={k}" for c, k in counts.items() if c != cam_name)
                + ")"
            )
    cams = list(rig.cameras)
    if ep.sensor_depth_path.exists():
        _check_array(
            ep.sensor_depth_path, "depth", np.uint16,
            (len(cams), meta.n_frames) + _image_shape(rig), report,
        )
    if ep.tactile_path.exists():
        pads = list(rig.tactile_pads)
        if not pads:
            report.problems.append(
                f"{ep.tactile_path}: tactile frames present but rig.json has no 'tactile_pads'"
            )
        else:
            p0 = rig.tactile_pads[pads[0]]
            _check_array(ep.tactile_path, "frames", np.uint8, (len(pads), meta.n_frames, p0.height, p0.width), report)
    if (ep.dir / TIMESTAMPS_FILE).exists():
        _check_timestamps(ep.dir / TIMESTAMPS_FILE, list(rig.cameras) + list(rig.tactile_pads), meta.n_frames, report)
    if ep.has_truth:
        _check_truth(ep, meta.n_frames, len(cams), report)


def _check_timestamps(path: Path, streams: list[str], n_frames: int, report: Report) -> None:
    """timestamps.json (optional, recorded episodes): a non-decreasing series per stream."""
    import json

    try:
        data = json.loads(path.read_text())
        series = data["streams"]
        if data.get("schema") != TIMESTAMPS_SCHEMA or not isinstance(series, dict):
            raise ValueError(f"expected schema {TIMESTAMPS_SCHEMA!r} with a 'streams' mapping")
    except (OSError, ValueError, KeyError, TypeError) as e:
        report.problems.append(f"{path}: not a timestamps file ({type(e).__name__}: {e})")
        return
    for name, ts in series.items():
        if name not in streams:
            report.problems.append(f"{path}: stream '{name}' is neither a camera nor a pad of rig.json")
            continue
        t = np.asarray(ts, dtype=float) if isinstance(ts, list) else np.zeros(0)
        if len(t) != n_frames:
            report.problems.append(f"{path}: streams.{name} has {len(t)} timestamps, meta.json n_frames={n_frames}")
        elif not np.all(np.isfinite(t)):
            report.problems.append(f"{path}: streams.{name}: non-finite timestamp at frame {int(np.argmin(np.isfinite(t)))}")
        elif np.any(np.diff(t) < 0):
            report.problems.append(f"{path}: streams.{name}: time goes backwards at frame {int(np.argmax(np.diff(t) < 0)) + 1}")


def _image_shape(rig: Rig) -> tuple[int, int]:
    c = next(iter(rig.cameras.values()))
    return (c.height, c.width)


def _check_video_size(path: Path, width: int, height: int, report: Report) -> None:
    import cv2

    cap = cv2.VideoCapture(str(path))
    w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    cap.release()
    if (w, h) != (width, height):
        report.problems.append(
            f"{path}: frames are {w}x{h}, rig.json says {width}x{height} for this camera"
        )


def _check_array(path: Path, name: str, dtype, shape: tuple, report: Report) -> None:
    from pipeline.store import open_zarr

    try:
        arr = open_zarr(path)[name]
    except Exception as e:  # noqa: BLE001 - any failure to open is a format problem to report
        report.problems.append(f"{path}: cannot read array '{name}' ({type(e).__name__}: {e})")
        return
    if arr.dtype != dtype:
        report.problems.append(f"{path}/{name}: dtype {arr.dtype}, expected {np.dtype(dtype)}")
    if tuple(arr.shape) != tuple(shape):
        report.problems.append(f"{path}/{name}: shape {tuple(arr.shape)}, expected {tuple(shape)}")


def _check_truth(ep: Episode, n_frames: int, n_cams: int, report: Report) -> None:
    from pipeline.store import open_zarr

    path = ep.truth_path
    try:
        g = open_zarr(path)
    except Exception as e:  # noqa: BLE001
        report.problems.append(f"{path}: cannot open truth ({e})")
        return
    if g.attrs.get("schema") != TRUTH_SCHEMA:
        report.problems.append(f"{path}: attrs.schema is {g.attrs.get('schema')!r}, expected {TRUTH_SCHEMA!r}")
    if "object_poses" not in g:
        report.problems.append(f"{path}: missing array 'object_poses'")
        return
    poses = g["object_poses"][...]
    if poses.shape[0] != n_frames:
        report.problems.append(f"{path}/object_poses: {poses.shape[0]} frames, meta.json says {n_frames}")
    bad = ~np.isfinite(poses).all(axis=(-1, -2))
    if bad.any():
        t, k = np.argwhere(bad)[0]
        report.problems.append(
            f"{path}/object_poses: NaN or infinite pose at frame {t}, object {k} "
            f"({int(bad.sum())} bad poses in all)"
        )
    for name in ("depth", "segmentation"):
        if name in g and g[name].shape[:2] != (n_cams, n_frames):
            report.problems.append(
                f"{path}/{name}: leading shape {g[name].shape[:2]}, expected (cameras={n_cams}, frames={n_frames})"
            )
