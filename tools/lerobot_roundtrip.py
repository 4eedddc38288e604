"""The LeRobot round trip of an export: LeRobot's own reader against our frames (`make check-lerobot`).

Two halves, each run in its own venv, because lerobot 0.4.4 can't share ocra's (torch and
opencv pins, docs/lerobot.md):

    .venv-lerobot/bin/python tools/lerobot_roundtrip.py load EXPORT_DIR DUMP_DIR
        LeRobotDataset(repo_id, root=EXPORT_DIR) (local only), every frame of every episode via
        dataset[i] (its video decoder, its parquet reader), saved as DUMP_DIR/<episode>.npz:
        images as uint8 (LeRobot gives float32 in [0, 1]), every other feature as returned.
    .venv/bin/python tools/lerobot_roundtrip.py compare DATASET_ZARR TACTILE_FORCES DUMP_DIR
        each episode's npz against ocra_train.lerobot_export.episode_frames (what the export
        was built from): images, state, action, cloud and force fields bit-for-bit equal.
        Prints one line per episode and `lerobot_roundtrip: equal N/N episodes`; exit 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np


def load(export_dir: Path, dump_dir: Path) -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")  # the dataset is local; never reach for the hub
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(f"ocra/{export_dir.name}", root=export_dir)
    dump_dir.mkdir(parents=True, exist_ok=True)
    video_keys = set(ds.meta.video_keys)
    skip = {"timestamp", "frame_index", "episode_index", "index", "task_index", "task"}
    for ep in range(ds.meta.total_episodes):
        row = ds.meta.episodes[ep]
        items = [ds[i] for i in range(int(row["dataset_from_index"]), int(row["dataset_to_index"]))]
        arrays = {}
        for key in items[0]:
            if key in skip or key.endswith("_is_pad"):
                continue
            stacked = np.stack([it[key].numpy() for it in items])
            if key in video_keys:  # (T, 3, H, W) float in [0, 1] -> (T, H, W, 3) uint8
                stacked = np.round(np.moveaxis(stacked, 1, -1) * 255.0).astype(np.uint8)
            arrays[key] = stacked
        arrays["frame_index"] = np.array([int(it["frame_index"]) for it in items])
        np.savez(dump_dir / f"{ep:06d}.npz", **arrays)
        (dump_dir / f"{ep:06d}.json").write_text(json.dumps({"tasks": sorted({it["task"] for it in items})}))
    print(f"lerobot {export_dir}: {ds.meta.total_episodes} episodes, {ds.meta.total_frames} frames, "
          f"fps {ds.meta.fps}, features {sorted(ds.meta.features)}")


def compare(dataset: Path, tactile_forces: Path, dump_dir: Path, scene_cloud: bool = False) -> int:
    from ocra_train.lerobot_export import ExportLeRobotParams, episode_frames, open_dataset

    params = ExportLeRobotParams(scene_cloud=scene_cloud)
    view = open_dataset(dataset, tactile_forces)
    equal = 0
    for i, ep_id in enumerate(view.attrs["episode_ids"]):
        ours = episode_frames(view, i, params)
        path = dump_dir / f"{i:06d}.npz"
        if not path.is_file():
            print(f"episode {i} ({ep_id}): LeRobot gave no frames ({path} missing)")
            continue
        theirs = dict(np.load(path))
        T = len(next(iter(ours.values())))
        problems = []
        if not np.array_equal(theirs.pop("frame_index"), np.arange(T)):
            problems.append("frame_index is not 0..T-1")
        for key, a in ours.items():
            b = theirs.pop(key, None)
            if b is None:
                problems.append(f"{key} missing")
            elif a.shape != b.shape or not np.array_equal(a, b.astype(a.dtype)):
                diff = "shape" if a.shape != b.shape else f"max |diff| {np.abs(a.astype(float) - b).max():.3g}"
                problems.append(f"{key} differs ({a.shape} vs {b.shape}, {diff})")
        if theirs:
            problems.append(f"extra features {sorted(theirs)}")
        equal += not problems
        print(f"episode {i} ({ep_id}): {T} frames " + ("equal" if not problems else "; ".join(problems)))
    n = len(view.attrs["episode_ids"])
    print(f"lerobot_roundtrip: equal {equal}/{n} episodes")
    return 0 if equal == n else 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="mode", required=True)
    a = sub.add_parser("load")
    a.add_argument("export_dir", type=Path)
    a.add_argument("dump_dir", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("dataset", type=Path)
    c.add_argument("tactile_forces", type=Path)
    c.add_argument("dump_dir", type=Path)
    c.add_argument("--scene-cloud", action="store_true")
    args = ap.parse_args()
    if args.mode == "load":
        load(args.export_dir.resolve(), args.dump_dir)
    else:
        sys.exit(compare(args.dataset, args.tactile_forces, args.dump_dir, args.scene_cloud))


if __name__ == "__main__":
    main()
