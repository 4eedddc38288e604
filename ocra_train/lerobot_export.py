"""A task's training dataset as a LeRobot v3.0 dataset (the layout in pipeline/lerobot.py).

Reads data/dataset/<task>.zarr (ocra_train/dataset.py) and, for tasks with tactile pads,
data/tactile_forces/<task>/<ep>.zarr (`totals`, for the grip force at each frame). Features,
per frame, in the dataset's units (metres, newtons) and its episode order:

    observation.images.<cam>      video (S, S, 3)   the dataset's RGB frames (dataset.image_size)
    observation.state             float32 (10,)     object pose [x, y, z, rot6d (6)] + grip force (N):
                                                    the mean normal force of the pads at this frame
    observation.point_cloud       float32 (N, 4)    object-centric cloud: world xyz + label
                                                    (1 manipulated, 2.. context), N = dataset.n_points
    observation.tactile.<pad>     float32 (3, h, w) the pad's force field (normal, shear_x, shear_y), N per cell
    observation.scene_cloud       float32 (M, 3)    only with export_lerobot.scene_cloud
    action                        float32 (10,)     the object's relative SE(3) motion to the next
                                                    frame + the next frame's grip force (pipeline/actions.py)

Each episode's task string is built from its prompts (meta.json): "<task>: <manipulated>
(context: <objects>)". `episode_frames` is the one definition of what a frame holds; the
round-trip check (tools/lerobot_roundtrip.py) compares LeRobot's frames against it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline import store
from pipeline.actions import ACTION_NAMES
from pipeline.config import section
from pipeline.formats import Episode, FormatError
from pipeline.lerobot import Feature, LeRobotExportError, lerobot_dataset
from ocra_policy.observation import ACTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key

STATE_NAMES = ["x", "y", "z", "r6_0", "r6_1", "r6_2", "r6_3", "r6_4", "r6_5", "grip_force_n"]
TACTILE_PREFIX = TACTILE + "."


@section("export_lerobot")
@dataclass(frozen=True)
class ExportLeRobotParams:
    robot_type: str = "ocra_object_centric"  # info.json robot_type: object motion + grip force, not joints
    scene_cloud: bool = False  # also export the scene cloud without masks (the DP w/o OC input)


def task_string(task: str, episode: Episode) -> str:
    """The episode's language instruction, from its prompts."""
    p = episode.meta().prompts
    context = f" (context: {', '.join(p.context)})" if p.context else ""
    return f"{task}: {p.manipulated}{context}"


@dataclass(frozen=True)
class DatasetView:
    """What the export reads of one task: the dataset group and the episodes' force totals."""

    group: object
    attrs: dict
    ends: np.ndarray
    tactile_dir: Path | None

    @property
    def n_episodes(self) -> int:
        return len(self.ends)

    def span(self, i: int) -> slice:
        return slice(int(self.ends[i - 1]) if i else 0, int(self.ends[i]))


def open_dataset(dataset: Path, tactile_forces: Path | None) -> DatasetView:
    if not (Path(dataset) / "zarr.json").exists():
        raise FileNotFoundError(f"{dataset}: no dataset artifact; run `dvc repro dataset` (or the dataset stage) first")
    g = store.open_zarr(dataset)
    attrs = dict(g.attrs)
    ends = np.asarray(g["meta/episode_ends"][:])
    if attrs.get("has_tactile") and (tactile_forces is None or not Path(tactile_forces).is_dir()):
        raise FileNotFoundError(f"{dataset} has tactile data but {tactile_forces} (the tactile_forces artifacts "
                                "that give each frame's grip force) is missing")
    return DatasetView(g, attrs, ends, Path(tactile_forces) if attrs.get("has_tactile") else None)


def pad_names(view: DatasetView) -> list[str]:
    if view.tactile_dir is None:
        return []
    first = view.tactile_dir / f"{view.attrs['episode_ids'][0]}.zarr"
    pads = list(store.open_zarr(first).attrs.get("pads", []))
    n = int(view.attrs.get("n_pads", 0))
    return pads if len(pads) == n else [f"pad{i}" for i in range(n)]


def features(view: DatasetView, params: ExportLeRobotParams) -> list[Feature]:
    g = view.group
    out = [Feature(image_key(cam), "video", tuple(g[f"data/{image_key(cam)}"].shape[1:]))
           for cam in view.attrs["cameras"]]
    out.append(Feature(STATE, "float32", (len(STATE_NAMES),), list(STATE_NAMES)))
    out.append(Feature(POINT_CLOUD, "float32", tuple(g[f"data/{POINT_CLOUD}"].shape[1:]), ["point", "xyz_label"]))
    if params.scene_cloud:
        out.append(Feature(SCENE_CLOUD, "float32", tuple(g[f"data/{SCENE_CLOUD}"].shape[1:]), ["point", "xyz"]))
    if view.tactile_dir is not None:
        shape = tuple(g[f"data/{TACTILE}"].shape[2:])
        out += [Feature(TACTILE_PREFIX + pad, "float32", shape, ["normal_shear_x_shear_y", "row", "col"])
                for pad in pad_names(view)]
    out.append(Feature(ACTION, "float32", (len(ACTION_NAMES),), list(ACTION_NAMES)))
    return out


def grip_force(view: DatasetView, i: int, T: int) -> np.ndarray:
    """(T,) mean normal force of the pads at each frame of episode i (0 without tactile): the
    quantity the action's last entry holds for the next frame."""
    if view.tactile_dir is None:
        return np.zeros(T, np.float32)
    ep = view.attrs["episode_ids"][i]
    path = view.tactile_dir / f"{ep}.zarr"
    try:
        totals = np.asarray(store.open_zarr(path)["totals"][:])
    except (FileNotFoundError, KeyError) as e:
        raise FileNotFoundError(f"episode {ep}: {path}: {e}") from None
    if totals.ndim != 3 or totals.shape[1] != T:
        raise LeRobotExportError(f"episode {ep}: {path} 'totals' is {totals.shape}, expected (pads, {T}, 3)")
    return totals[:, :, 0].mean(axis=0).astype(np.float32)


def episode_frames(view: DatasetView, i: int, params: ExportLeRobotParams) -> dict[str, np.ndarray]:
    """Episode i's frames under the LeRobot feature keys (each (T, *shape))."""
    g, span = view.group, view.span(i)
    out = {image_key(cam): np.asarray(g[f"data/{image_key(cam)}"][span]) for cam in view.attrs["cameras"]}
    state = np.asarray(g[f"data/{STATE}"][span], np.float32)
    out[STATE] = np.concatenate([state, grip_force(view, i, len(state))[:, None]], axis=1)
    out[POINT_CLOUD] = np.asarray(g[f"data/{POINT_CLOUD}"][span], np.float32)
    if params.scene_cloud:
        out[SCENE_CLOUD] = np.asarray(g[f"data/{SCENE_CLOUD}"][span], np.float32)
    if view.tactile_dir is not None:
        tac = np.asarray(g[f"data/{TACTILE}"][span], np.float32)  # (T, pads, 3, h, w)
        for p, pad in enumerate(pad_names(view)):
            out[TACTILE_PREFIX + pad] = tac[:, p]
    out[ACTION] = np.asarray(g[f"data/{ACTION}"][span], np.float32)
    return out


def iter_episodes(view: DatasetView, params: ExportLeRobotParams) -> Iterator[tuple[str, dict]]:
    for i, ep in enumerate(view.attrs["episode_ids"]):
        yield ep, episode_frames(view, i, params)


def export_lerobot(raw: Path, dataset: Path, tactile_forces: Path | None, out: Path,
                   params: ExportLeRobotParams | None = None) -> dict:
    """Write the LeRobot dataset of one task at `out` (atomically); returns {episodes, frames}."""
    from pipeline.progress import progress_bar

    params = params or ExportLeRobotParams()
    view = open_dataset(Path(dataset), tactile_forces)
    task = view.attrs["task"]
    feats = features(view, params)
    with lerobot_dataset(out, int(round(view.attrs["fps"])), feats, params.robot_type) as writer:
        with progress_bar(f"export_lerobot {task}", total=view.n_episodes) as advance:
            for ep_id, frames in iter_episodes(view, params):
                try:
                    episode = Episode(Path(raw), ep_id)
                    instruction = task_string(task, episode)
                except (FileNotFoundError, FormatError) as e:
                    raise LeRobotExportError(f"episode {ep_id}: {e}") from None
                writer.add_episode(frames, instruction, name=ep_id)
                advance()
        summary = {"episodes": view.n_episodes, "frames": int(view.ends[-1])}
    return summary
