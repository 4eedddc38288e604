"""Build a task's training dataset from the pipeline's per-episode artifacts.

Inputs per episode (every array indexed by the same T frames):

    data/clouds/<task>/<ep>.zarr          object_cloud (T, N, 4) xyz + label, scene_cloud (T, M, 3)
    data/trajectories/<task>/<ep>.zarr    poses (T, 4, 4) T_world_object of the manipulated object
                                          (cleaned: dataset.max_step_*, smooth_steps)
    data/tactile_forces/<task>/<ep>.zarr  force_field (pads, T, 3, h, w), totals (pads, T, 3) [normal, sx, sy]
    data/raw/<task>/episodes/<ep>/<cam>.mp4

Output: one Zarr group laid out like Diffusion Policy's ReplayBuffer, with LeRobot key names:

    data/observation.point_cloud   (F, n_points, 4) float32      F = frames of all episodes
    data/observation.scene_cloud   (F, n_scene_points, 3) float32
    data/observation.images.<cam>  (F, S, S, 3) uint8            S = dataset.image_size
    data/observation.tactile       (F, pads, 3, h, w) float16    (only when the task has tactile)
    data/observation.state         (F, 9) float32                object pose (pipeline.actions)
    data/action                    (F, 10) float32               object motion + grip force
    meta/episode_ends              (E,) int64                    exclusive end frame of each episode
    stats/<key>/{min,max,mean,std} per-feature statistics of the TRAIN episodes only (also for
                                   observation.motion, the per-step motion the policy derives
                                   from consecutive states)
    attrs: schema, task, episode_ids, train_episodes, val_episodes (indices), cameras, fps, ...

Episodes are split into train/val whole (never frames of one episode on both sides), so the
held-out error measures generalisation to new demonstrations.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import store
from pipeline.registration.metrics import read_truth_object_poses
from pipeline.registration.smooth import clean_trajectory
from pipeline.registration.track import manipulated_points
from pipeline.formats import Episode, read_rig
from pipeline.geometry.se3 import rotation_distance_deg
from pipeline.progress import progress_bar
from pipeline.tasks import ROTATION_MODES
from pipeline.video import read_video
from pipeline.actions import actions_from_poses, pose_to_state, state_to_pose
from ocra_train.config import DatasetParams
from ocra_policy.normalize import compute_stats
from ocra_policy.observation import ACTION, MOTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key, resize_rgb

DATASET_SCHEMA = "ocra.dataset/1"
STATS_KEYS = (ACTION, STATE, POINT_CLOUD, SCENE_CLOUD, MOTION)


class DatasetError(ValueError):
    """An input artifact is missing or inconsistent; the message names episode, file and field."""


@dataclass(frozen=True)
class EpisodeSources:
    """Where one episode's inputs are; `tactile` is None for a task recorded without tactile pads."""

    episode: Episode
    clouds: Path
    trajectory: Path
    tactile: Path | None = None

    @property
    def episode_id(self) -> str:
        return self.episode.episode_id


def episode_sources(episodes: Sequence[Episode], clouds_dir: Path, traj_dir: Path, tactile_dir: Path | None):
    out = []
    for ep in episodes:
        tac = None if tactile_dir is None else Path(tactile_dir) / f"{ep.episode_id}.zarr"
        out.append(
            EpisodeSources(ep, Path(clouds_dir) / f"{ep.episode_id}.zarr", Path(traj_dir) / f"{ep.episode_id}.zarr",
                           tac if tac is not None and tac.exists() else None)
        )
    return out


def split_episodes(n: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """(train, val) episode indices; at least one val episode when n >= 2 and val_fraction > 0."""
    n_val = int(round(n * val_fraction))
    if val_fraction > 0 and n >= 2:
        n_val = min(max(n_val, 1), n - 1)
    else:
        n_val = 0
    perm = np.random.default_rng(seed).permutation(n)
    return sorted(int(i) for i in perm[n_val:]), sorted(int(i) for i in perm[:n_val])


def _subsample(points: np.ndarray, n: int, seed: int) -> np.ndarray:
    """The same random n points of every frame (with repeats when a frame has fewer)."""
    N = points.shape[1]
    rng = np.random.default_rng(seed)
    idx = rng.permutation(N)[:n] if N >= n else rng.choice(N, n, replace=True)
    return np.ascontiguousarray(points[:, idx], dtype=np.float32)


def _check_frames(name: str, arr: np.ndarray, T: int, where: Path, axis: int = 0) -> None:
    if arr.shape[axis] != T:
        raise DatasetError(f"{where}: '{name}' has {arr.shape[axis]} frames along axis {axis}, expected {T}")


def object_centroids(object_cloud: np.ndarray, n_valid: np.ndarray | None, min_points: int = 30) -> np.ndarray:
    """(T, 3) centroid of the manipulated points per frame (NaN with fewer than `min_points`)."""
    return np.array([p.mean(axis=0) if len(p) >= min_points else np.full(3, np.nan)
                     for p in manipulated_points(object_cloud, n_valid)])


def load_episode(src: EpisodeSources, cameras: Sequence[str], params: DatasetParams, index: int,
                 rotation: str = "registered", heading_period_deg: float = 360.0) -> dict:
    """One episode's per-frame arrays (T, ...) under the dataset keys, plus its tactile cell size.
    `rotation` "none" keeps the first frame's orientation throughout, "yaw" only the heading
    (`heading_track`, modulo `heading_period_deg`) (tasks.<task>.rotation)."""
    try:
        clouds, _ = store.read_zarr(src.clouds, ["object_cloud", "scene_cloud", "n_valid"])
        traj, _ = store.read_zarr(src.trajectory)
        poses = traj["poses"].astype(np.float64)
    except (FileNotFoundError, KeyError) as e:
        raise DatasetError(f"episode {src.episode_id}: {e}") from None
    T = len(poses)
    obj, scene = clouds["object_cloud"], clouds["scene_cloud"]
    _check_frames("object_cloud", obj, T, src.clouds)
    _check_frames("scene_cloud", scene, T, src.clouds)
    if obj.ndim != 3 or obj.shape[-1] != 4:
        raise DatasetError(f"{src.clouds}: 'object_cloud' must be (T, N, 4) xyz + label, got {obj.shape}")
    if not np.all(np.isfinite(poses)):
        raise DatasetError(f"{src.trajectory}: 'poses' has non-finite values")
    bad = None
    if "flagged" in traj and "recovered" in traj:  # registration's quality gate, per step
        bad = np.asarray(traj["flagged"], bool) & ~np.asarray(traj["recovered"], bool)
    registered = poses.copy()
    poses, replaced = clean_trajectory(poses, bad, params.max_step_rotation_deg, params.max_step_translation_m,
                                       params.smooth_steps, object_centroids(obj, clouds["n_valid"]),
                                       params.anchor_window)
    if rotation == "none":
        poses[:, :3, :3] = poses[0, :3, :3]
    elif rotation == "yaw":
        poses[:, :3, :3] = heading_track(registered[:, :3, :3], heading_period_deg, params.smooth_steps)
    out = {
        POINT_CLOUD: _subsample(obj, params.n_points, params.split_seed + 2 * index),
        SCENE_CLOUD: _subsample(scene[..., :3], params.n_scene_points, params.split_seed + 2 * index + 1),
        STATE: pose_to_state(poses).astype(np.float32),
    }
    force = np.zeros(T)
    cell_mm = None
    if src.tactile is not None:
        tac, attrs = store.read_zarr(src.tactile, ["force_field", "totals"])
        ff, totals = tac["force_field"], tac["totals"]
        _check_frames("force_field", ff, T, src.tactile, axis=1)
        _check_frames("totals", totals, T, src.tactile, axis=1)
        # (T, pads, 3, h, w); float16 as the tactile_forces stage writes it (halves memory)
        out[TACTILE] = np.ascontiguousarray(np.swapaxes(ff, 0, 1), dtype=np.float16)
        force = totals[:, :, 0].mean(axis=0)  # mean normal force of the pads
        cell_mm = attrs.get("cell_mm")
    out[ACTION] = actions_from_poses(poses, force, params.action)
    n_frames = src.episode.meta().n_frames
    if n_frames != T:
        raise DatasetError(f"{src.trajectory}: {T} poses but meta.json says n_frames={n_frames}")
    for cam in cameras:
        frames = read_video(src.episode.video_path(cam), expected_frames=T)
        out[image_key(cam)] = resize_rgb(frames, params.image_size)
    truth = read_truth_object_poses(src.episode)  # metrics only: how far the labels are from the truth
    has_truth = truth is not None and len(truth) == T
    label_err = label_position_error_mm(poses, truth) if has_truth else None
    label_rot = None  # labels that turn only: "none" keeps frame 0's orientation
    if has_truth and rotation != "none":
        label_rot = (heading_error_deg(poses, truth, heading_period_deg) if rotation == "yaw"
                     else label_rotation_error_deg(poses, truth))
    return {"arrays": out, "cell_mm": cell_mm, "replaced_steps": int(replaced.sum()), "label_err_mm": label_err,
            "label_rot_err_deg": label_rot}


def heading_track(R: np.ndarray, period_deg: float = 360.0, window: int = 1) -> np.ndarray:
    """(T, 3, 3) registered rotations kept to their turn about the world's z since frame 0, for
    `rotation: yaw` (a tool held upright and moved on a table, whose tilt its thin parts cannot
    fix but whose heading is the task). Each frame's dR = R_t R_0^T gives the heading of the turn
    about z nearest it (least squares: theta = atan2(dR_10 - dR_01, dR_00 + dR_11)); the headings
    are unwrapped modulo `period_deg` (the turn under which the object looks the same: 180 for
    a two-faced broom head, whose registration may settle on either face), smoothed over
    `window` frames, and applied to R_0.

    The registered rotations, not the cleaned ones: frame-to-model tracking is drift-free, while
    the cleaning bridges steps past `max_step_rotation_deg` from their neighbours, which loses
    most of a fast turn (the sweep's reach turns the broom up to 150 degrees in under a second)."""
    theta = np.unwrap(_headings(R), period=np.radians(period_deg))
    if window > 1:
        pad = window // 2
        theta = np.convolve(np.pad(theta, pad, mode="edge"), np.ones(window) / window, mode="valid")
    c, s = np.cos(theta), np.sin(theta)
    Rz = np.zeros_like(R)
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    return Rz @ R[:1]


def _headings(R: np.ndarray) -> np.ndarray:
    """(T,) heading (rad) of the turn about z nearest each frame's dR = R_t R_0^T."""
    dR = R @ np.swapaxes(R[:1], 1, 2)
    return np.arctan2(dR[:, 1, 0] - dR[:, 0, 1], dR[:, 0, 0] + dR[:, 1, 1])


def heading_error_deg(poses: np.ndarray, truth_poses: np.ndarray, period_deg: float = 360.0) -> float:
    """Median over frames of the difference (modulo `period_deg`) between the labelled and the
    true heading turn since frame 0: a yaw label's own error."""
    period = np.radians(period_deg)
    diff = np.abs((_headings(poses[:, :3, :3]) - _headings(truth_poses[:, :3, :3]) + period / 2) % period
                  - period / 2)
    return float(np.degrees(np.median(diff)))


def label_rotation_error_deg(poses: np.ndarray, truth_poses: np.ndarray) -> float:
    """Median over frames of the angle between the labelled and the true turn since frame 0
    (R_t R_0^T; both frames' axes differ, their turns compare)."""
    est = poses[:, :3, :3] @ poses[0, :3, :3].T
    true = truth_poses[:, :3, :3] @ truth_poses[0, :3, :3].T
    return float(np.median(rotation_distance_deg(est, true)))


def _label_errors(pos_mm: list[float], rot_deg: list[float]) -> dict:
    """The labels against the truth, over episodes: each episode's largest position error and,
    for labels that turn, its median turn error."""
    out = {}
    if pos_mm:
        out = {"label_pos_err_mm_max_median": float(np.median(pos_mm)), "label_pos_err_mm_max": float(np.max(pos_mm))}
    if rot_deg:
        out.update(label_rot_err_deg_median=float(np.median(rot_deg)), label_rot_err_deg_max=float(np.max(rot_deg)))
    return out


def label_position_error_mm(poses: np.ndarray, truth_poses: np.ndarray) -> float:
    """Largest distance (mm) between the labelled and the true displacement from frame 0: the
    labelled track's worst position error in the episode (both frames' origins differ, their
    displacements compare)."""
    est = poses[:, :3, 3] - poses[0, :3, 3]
    true = truth_poses[:, :3, 3] - truth_poses[0, :3, 3]
    return float(1000.0 * np.linalg.norm(est - true, axis=1).max())


def build_dataset(
    sources: Sequence[EpisodeSources],
    out_path: str | Path,
    params: DatasetParams,
    task: str,
    manifest: dict | None = None,
    rotation: str = "registered",
    heading_period_deg: float = 360.0,
) -> dict:
    """Write the dataset Zarr at `out_path`; returns a summary (episodes, frames, split).
    The labels' rotation is the task's (`tasks.<task>.rotation`, pipeline/tasks.py): "registered"
    the trajectory's SE(3) rotation; "yaw" its heading only (`heading_track`); "none" the first
    frame's orientation (an upright cup carried and set down: registering a symmetric, partly
    seen cup tilts by 15-20 deg over a demo that never tilts it, and a policy trained on that
    tilts the gripper, docs/policy.md)."""
    if not sources:
        raise DatasetError(f"task {task}: no episodes to build a dataset from")
    rig = read_rig(sources[0].episode.task_dir)
    cameras = rig.camera_names
    has_tactile = [s.tactile is not None for s in sources]
    if any(has_tactile) and not all(has_tactile):
        missing = [s.episode_id for s, h in zip(sources, has_tactile) if not h]
        raise DatasetError(f"task {task}: episodes {missing} have no tactile_forces artifact but others do")
    if rotation not in ROTATION_MODES:
        raise DatasetError(f"task {task}: rotation must be one of {', '.join(ROTATION_MODES)}, got {rotation!r}")
    episodes, cell_mm, replaced, label_err, label_rot = [], None, 0, [], []
    with progress_bar(f"dataset {task}", total=len(sources)) as advance:
        for i, src in enumerate(sources):
            ep = load_episode(src, cameras, params, i, rotation, heading_period_deg)
            episodes.append(ep["arrays"])
            cell_mm = ep["cell_mm"] if ep["cell_mm"] is not None else cell_mm
            replaced += ep["replaced_steps"]
            if ep["label_err_mm"] is not None:
                label_err.append(ep["label_err_mm"])
            if ep["label_rot_err_deg"] is not None:
                label_rot.append(ep["label_rot_err_deg"])
            advance()
    lengths = [len(e[ACTION]) for e in episodes]
    train, val = split_episodes(len(episodes), params.val_fraction, params.split_seed)
    arrays = {f"data/{k}": np.concatenate([e[k] for e in episodes]) for k in episodes[0]}
    arrays["meta/episode_ends"] = np.cumsum(lengths).astype(np.int64)
    for key in STATS_KEYS:
        if key == MOTION:  # per-step object motion between observations (derived from the states)
            values = [actions_from_poses(state_to_pose(episodes[i][STATE]), np.zeros(lengths[i]))[:-1, :9] for i in train]
        else:
            values = [episodes[i][key] for i in train]
        stats = compute_stats(np.concatenate(values))
        for name, v in stats.items():
            arrays[f"stats/{key}/{name}"] = v
    fps = sources[0].episode.meta().fps
    attrs = {
        "schema": DATASET_SCHEMA,
        "task": task,
        "episode_ids": [s.episode_id for s in sources],
        "train_episodes": train,
        "val_episodes": val,
        "cameras": cameras,
        "fps": fps,
        "action_mode": params.action,
        "rotation": rotation,
        **({"heading_period_deg": float(heading_period_deg)} if rotation == "yaw" else {}),
        "image_size": params.image_size,
        "has_tactile": bool(all(has_tactile)),
        "n_pads": int(episodes[0][TACTILE].shape[1]) if all(has_tactile) else 0,
        "tactile_cell_mm": float(cell_mm) if cell_mm is not None else 0.4,
        "keys": sorted(episodes[0]),
    }
    summary = {
        "episodes": len(episodes),
        "episodes_train": len(train),
        "episodes_val": len(val),
        "frames": int(sum(lengths)),
        "replaced_steps": replaced,  # trajectory steps bridged by the cleaning
        "has_tactile": attrs["has_tactile"],
    }
    summary.update(_label_errors(label_err, label_rot))
    frame_axes = {k: (1 if k.startswith("data/") else 0) for k in arrays}
    manifest = None if manifest is None else {**manifest, "summary": summary}  # lets a cache hit report it
    store.write_zarr(out_path, arrays, attrs=attrs, frame_axes=frame_axes, manifest=manifest)
    return summary
