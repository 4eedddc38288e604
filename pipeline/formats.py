"""ocra's input contract: the raw episode format a camera rig (or the simulator) writes.

    <root>/<task>/rig.json                    calibrated rig, shared by the task's episodes
    <root>/<task>/episodes/<id>/rig.json      optional: this episode's own calibration (same camera
                                              and pad names), e.g. the simulator's randomised rigs
    <root>/<task>/episodes/<id>/meta.json     one demonstration
    <root>/<task>/episodes/<id>/<camera>.mp4  synchronized RGB, one file per camera in rig.json
    <root>/<task>/episodes/<id>/depth.zarr    optional sensor depth, uint16 mm, (camera, T, H, W)
    <root>/<task>/episodes/<id>/tactile.zarr  optional tactile frames, uint8, (pad, T, H, W)
    <root>/<task>/episodes/<id>/timestamps.json  optional: per stream, the time of every frame
    <root>/<task>/episodes/<id>/truth/        simulator only: truth.zarr (see docs/formats.md)

Readers here are strict: a malformed file raises `FormatError` naming the file and field, so
`ocra validate` and every stage report the same precise message. See docs/formats.md.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.geometry.camera import PinholeCamera

RIG_SCHEMA = "ocra.rig/1"
EPISODE_SCHEMA = "ocra.episode/1"
TRUTH_SCHEMA = "ocra.truth/1"
SENSOR_DEPTH_FILE = "depth.zarr"
TACTILE_FILE = "tactile.zarr"
TIMESTAMPS_FILE = "timestamps.json"  # optional: each stream's own time of every frame
TIMESTAMPS_SCHEMA = "ocra.timestamps/1"
TRUTH_DIR = "truth"
TRUTH_FILE = "truth.zarr"
PAD_NAMES = ("left", "right")


class FormatError(ValueError):
    """A raw file does not follow the format; the message names file, field and what to do."""


# ----------------------------------------------------------------------------- rig


@dataclass(frozen=True)
class TactilePad:
    width: int
    height: int
    mm_per_px: float

    def to_dict(self) -> dict[str, Any]:
        return {"width": self.width, "height": self.height, "mm_per_px": self.mm_per_px}


@dataclass(frozen=True)
class Rig:
    """The calibrated rig: cameras (OpenCV convention), optional tactile pads and robot base."""

    cameras: dict[str, PinholeCamera]
    tactile_pads: dict[str, TactilePad] = field(default_factory=dict)
    T_world_robot_base: np.ndarray | None = None

    @property
    def camera_names(self) -> list[str]:
        return list(self.cameras)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "schema": RIG_SCHEMA,
            "cameras": {n: c.to_dict() for n, c in self.cameras.items()},
        }
        if self.tactile_pads:
            d["tactile_pads"] = {n: p.to_dict() for n, p in self.tactile_pads.items()}
        if self.T_world_robot_base is not None:
            d["T_world_robot_base"] = np.asarray(self.T_world_robot_base).tolist()
        return d


def _matrix(value: Any, shape: tuple[int, ...], where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise FormatError(f"{where}: not a numeric matrix ({e})") from None
    if arr.shape != shape:
        dims = "x".join(map(str, arr.shape)) or "scalar"
        raise FormatError(f"{where}: expected {'x'.join(map(str, shape))}, got {dims}")
    if not np.all(np.isfinite(arr)):
        raise FormatError(f"{where}: contains NaN or infinite values")
    return arr


def _require(d: dict, key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise FormatError(f"{where}: missing field '{key}'")
    return d[key]


def _positive_int(value: Any, where: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise FormatError(f"{where}: expected a positive integer, got {value!r}")
    return value


def _read_json(path: Path, what: str) -> dict:
    if not path.is_file():
        raise FormatError(f"{path}: missing {what}")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise FormatError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(data, dict):
        raise FormatError(f"{path}: expected a JSON object at the top level")
    return data


def rig_from_dict(d: dict, source: str = "rig.json") -> Rig:
    schema = d.get("schema")
    if schema != RIG_SCHEMA:
        raise FormatError(f"{source}: field 'schema' is {schema!r}, expected '{RIG_SCHEMA}'")
    cams_raw = _require(d, "cameras", source)
    if not isinstance(cams_raw, dict) or not cams_raw:
        raise FormatError(f"{source}: field 'cameras' must name at least one camera")
    cameras: dict[str, PinholeCamera] = {}
    for name, c in cams_raw.items():
        where = f"{source}: cameras.{name}"
        w = _positive_int(_require(c, "width", where), f"{where}.width")
        h = _positive_int(_require(c, "height", where), f"{where}.height")
        K = _matrix(_require(c, "K", where), (3, 3), f"{where}.K")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1 or K[1, 0] or K[2, 0] or K[2, 1]:
            raise FormatError(f"{where}.K: not a pinhole matrix [[fx,s,cx],[0,fy,cy],[0,0,1]]")
        dist = _matrix(c.get("dist", [0.0] * 5), (5,), f"{where}.dist")
        T = _matrix(_require(c, "T_world_cam", where), (4, 4), f"{where}.T_world_cam")
        _check_pose(T, f"{where}.T_world_cam")
        cameras[name] = PinholeCamera(width=w, height=h, K=K, dist=dist, T_world_cam=T)
    pads: dict[str, TactilePad] = {}
    for name, p in (d.get("tactile_pads") or {}).items():
        where = f"{source}: tactile_pads.{name}"
        mm = _require(p, "mm_per_px", where)
        if not isinstance(mm, (int, float)) or not mm > 0:
            raise FormatError(f"{where}.mm_per_px: expected a positive number, got {mm!r}")
        pads[name] = TactilePad(
            width=_positive_int(_require(p, "width", where), f"{where}.width"),
            height=_positive_int(_require(p, "height", where), f"{where}.height"),
            mm_per_px=float(mm),
        )
    base = None
    if d.get("T_world_robot_base") is not None:
        base = _matrix(d["T_world_robot_base"], (4, 4), f"{source}: T_world_robot_base")
        _check_pose(base, f"{source}: T_world_robot_base")
    return Rig(cameras=cameras, tactile_pads=pads, T_world_robot_base=base)


def _check_pose(T: np.ndarray, where: str) -> None:
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-4) or not math.isclose(
        float(np.linalg.det(R)), 1.0, abs_tol=1e-4
    ):
        raise FormatError(f"{where}: rotation part is not orthonormal with det +1")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise FormatError(f"{where}: last row must be [0, 0, 0, 1]")


def read_rig(task_dir: str | os.PathLike) -> Rig:
    path = Path(task_dir) / "rig.json"
    return rig_from_dict(_read_json(path, "rig file (the task's calibration)"), str(path))


def read_episode_rig(ep_dir: str | os.PathLike) -> Rig:
    """The rig an episode was recorded with: its own rig.json when it has one, else the task's.

    An episode's own rig must name the task rig's cameras and pads: every stage and the policy's
    inputs address streams by those names, whatever the rig's poses and intrinsics."""
    ep_dir = Path(ep_dir)
    task_dir = ep_dir.parent.parent
    task = read_rig(task_dir)
    own = ep_dir / "rig.json"
    if not own.is_file():
        return task
    rig = rig_from_dict(_read_json(own, "rig file (the episode's calibration)"), str(own))
    for what, mine, theirs in (("cameras", rig.cameras, task.cameras), ("tactile_pads", rig.tactile_pads,
                                                                         task.tactile_pads)):
        if list(mine) != list(theirs):
            raise FormatError(f"{own}: {what} are {list(mine)}, the task's {task_dir / 'rig.json'} names "
                              f"{list(theirs)}; an episode's own rig keeps the task's names (and order)")
    return rig


# ----------------------------------------------------------------------------- episode meta


@dataclass(frozen=True)
class Prompts:
    manipulated: str
    context: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"manipulated": self.manipulated, "context": list(self.context)}


@dataclass(frozen=True)
class EpisodeMeta:
    task: str
    fps: float
    n_frames: int
    prompts: Prompts
    source: str = "real"  # "sim" or "real"
    seed: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)  # free-form, e.g. the cup's weight class

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "schema": EPISODE_SCHEMA,
            "task": self.task,
            "fps": self.fps,
            "n_frames": self.n_frames,
            "prompts": self.prompts.to_dict(),
            "source": self.source,
        }
        if self.seed is not None:
            d["seed"] = self.seed
        if self.extra:
            d["extra"] = self.extra
        return d


def meta_from_dict(d: dict, source: str = "meta.json") -> EpisodeMeta:
    if d.get("schema") != EPISODE_SCHEMA:
        raise FormatError(
            f"{source}: field 'schema' is {d.get('schema')!r}, expected '{EPISODE_SCHEMA}'"
        )
    task = _require(d, "task", source)
    if not isinstance(task, str) or not task:
        raise FormatError(f"{source}: field 'task' must be a non-empty string")
    fps = _require(d, "fps", source)
    if not isinstance(fps, (int, float)) or isinstance(fps, bool) or not fps > 0:
        raise FormatError(f"{source}: field 'fps' must be a positive number, got {fps!r}")
    n_frames = _positive_int(_require(d, "n_frames", source), f"{source}: n_frames")
    p = _require(d, "prompts", source)
    manip = _require(p, "manipulated", f"{source}: prompts")
    if not isinstance(manip, str) or not manip.strip():
        raise FormatError(
            f"{source}: prompts.manipulated must name the manipulated object, e.g. 'red cup'"
        )
    context = p.get("context", [])
    if not isinstance(context, list) or not all(isinstance(c, str) and c.strip() for c in context):
        raise FormatError(f"{source}: prompts.context must be a list of object names")
    src = d.get("source", "real")
    if src not in ("sim", "real"):
        raise FormatError(f"{source}: field 'source' must be 'sim' or 'real', got {src!r}")
    return EpisodeMeta(
        task=task,
        fps=float(fps),
        n_frames=n_frames,
        prompts=Prompts(manip.strip(), tuple(c.strip() for c in context)),
        source=src,
        seed=d.get("seed"),
        extra=d.get("extra") or {},
    )


def read_meta(episode_dir: str | os.PathLike) -> EpisodeMeta:
    path = Path(episode_dir) / "meta.json"
    return meta_from_dict(_read_json(path, "episode description"), str(path))


# ----------------------------------------------------------------------------- layout


@dataclass(frozen=True)
class Episode:
    """Paths of one raw episode; nothing is read until asked."""

    task_dir: Path
    episode_id: str

    @property
    def dir(self) -> Path:
        return self.task_dir / "episodes" / self.episode_id

    def video_path(self, camera: str) -> Path:
        return self.dir / f"{camera}.mp4"

    @property
    def rig_path(self) -> Path:
        """The calibration this episode was recorded with: its own rig.json, else the task's."""
        own = self.dir / "rig.json"
        return own if own.is_file() else self.task_dir / "rig.json"

    def rig(self) -> Rig:
        return read_episode_rig(self.dir)

    @property
    def sensor_depth_path(self) -> Path:
        return self.dir / SENSOR_DEPTH_FILE

    @property
    def tactile_path(self) -> Path:
        return self.dir / TACTILE_FILE

    @property
    def truth_path(self) -> Path:
        return self.dir / TRUTH_DIR / TRUTH_FILE

    @property
    def has_truth(self) -> bool:
        return self.truth_path.exists()

    def meta(self) -> EpisodeMeta:
        return read_meta(self.dir)


def list_episodes(task_dir: str | os.PathLike) -> list[Episode]:
    """Episodes of a task folder in sorted order (ids sort as strings: zero-pad them)."""
    task_dir = Path(task_dir)
    ep_root = task_dir / "episodes"
    if not ep_root.is_dir():
        raise FormatError(f"{ep_root}: missing episodes/ folder (expected <task>/episodes/<id>/)")
    return [Episode(task_dir, p.name) for p in sorted(ep_root.iterdir()) if p.is_dir()]


def episode_id(index: int) -> str:
    return f"{index:06d}"


# ----------------------------------------------------------------------------- writing


def write_json_atomic(path: str | os.PathLike, data: dict) -> None:
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)


def write_rig(task_dir: str | os.PathLike, rig: Rig) -> None:
    Path(task_dir).mkdir(parents=True, exist_ok=True)
    write_json_atomic(Path(task_dir) / "rig.json", rig.to_dict())


def write_episode_rig(episode_dir: str | os.PathLike, rig: Rig) -> None:
    """An episode's own calibration (read_episode_rig), beside its meta.json."""
    Path(episode_dir).mkdir(parents=True, exist_ok=True)
    write_json_atomic(Path(episode_dir) / "rig.json", rig.to_dict())


def write_meta(episode_dir: str | os.PathLike, meta: EpisodeMeta) -> None:
    Path(episode_dir).mkdir(parents=True, exist_ok=True)
    write_json_atomic(Path(episode_dir) / "meta.json", meta.to_dict())
