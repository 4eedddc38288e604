"""Synthetic pipeline artifacts for tests and timing: raw episodes + clouds + trajectories + tactile.

A cup (label 1) is grasped, lifted and carried onto one of two bins (labels 2 and 3); heavy
cups go to bin 2, light ones to bin 3, so only touch tells where to go (as in Weight Sort),
and the grip force follows the weight. Everything is written in the formats the perception
and tactile stages produce (see ocra_train.dataset), at sizes chosen by the caller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline import store
from pipeline.formats import EpisodeMeta, Prompts, Rig, episode_id, write_meta, write_rig
from pipeline.geometry.camera import PinholeCamera
from pipeline.geometry.se3 import make_T, so3_exp
from pipeline.video import write_video

BINS = np.array([[0.15, -0.15, 0.0], [0.15, 0.15, 0.0]])  # heavy -> bin 0 (label 2), light -> bin 1


def _trajectory(rng: np.random.Generator, T: int, heavy: bool) -> np.ndarray:
    start = np.array([rng.uniform(-0.2, -0.1), rng.uniform(-0.1, 0.1), 0.0])
    goal = BINS[0 if heavy else 1] + np.array([0, 0, 0.05])
    s = np.clip((np.arange(T) / (T - 1) - 0.2) / 0.6, 0, 1)  # still, carry, still
    s = 0.5 - 0.5 * np.cos(np.pi * s)
    pos = start[None] + s[:, None] * (goal - start)[None]
    pos[:, 2] += 0.08 * np.sin(np.pi * s)  # lift on the way
    yaw = s * rng.uniform(-0.6, 0.6)
    return np.stack([make_T(so3_exp([0, 0, y]), p) for y, p in zip(yaw, pos)])


def _box_points(rng, n: int, half: np.ndarray) -> np.ndarray:
    return rng.uniform(-1, 1, (n, 3)) * half


def _render(poses: np.ndarray, size: int, cam: int) -> np.ndarray:
    """Top-down-ish views: cup (red) and bins (blue/green) as squares, camera-dependent offset."""
    T = len(poses)
    frames = np.full((T, size, size, 3), 90, np.uint8)

    def px(p):
        u = int((p[1] + 0.3) / 0.6 * size + (cam * 0.05 - 0.025) * size)
        v = int((p[0] + 0.3) / 0.6 * size - p[2] * size)
        return np.clip(u, 3, size - 4), np.clip(v, 3, size - 4)

    for t in range(T):
        for b, colour in zip(BINS, [(40, 40, 200), (40, 200, 40)]):
            u, v = px(b)
            frames[t, v - 4 : v + 4, u - 4 : u + 4] = colour
        u, v = px(poses[t, :3, 3])
        frames[t, v - 3 : v + 3, u - 3 : u + 3] = (220, 30, 30)
    return frames


def write_synthetic_artifacts(
    root: str | Path,
    task: str = "toy",
    episodes: int = 4,
    n_frames: int = 24,
    n_points: int = 256,
    n_scene_points: int = 512,
    image_size: int = 32,
    tactile_hw: tuple[int, int] = (12, 16),
    seed: int = 0,
    tactile: bool = True,
) -> dict[str, Path]:
    """Write data/{raw,clouds,trajectories,tactile_forces}/<task>/ under root; returns their dirs."""
    root = Path(root)
    dirs = {k: root / "data" / k / task for k in ("raw", "clouds", "trajectories", "tactile_forces")}
    cams = {f"cam{i}": PinholeCamera.from_fovy(50.0, image_size, image_size, T_world_cam=np.eye(4)) for i in range(2)}
    write_rig(dirs["raw"], Rig(cameras=cams))
    rng = np.random.default_rng(seed)
    cup_half, bin_half = np.array([0.02, 0.02, 0.04]), np.array([0.05, 0.05, 0.02])
    for e in range(episodes):
        eid = episode_id(e)
        heavy = bool(e % 2)
        poses = _trajectory(rng, n_frames, heavy)
        ep_dir = dirs["raw"] / "episodes" / eid
        write_meta(ep_dir, EpisodeMeta(task, 20.0, n_frames, Prompts("red cup", ("blue bin", "green bin")), "sim", seed=e))
        for i, cam in enumerate(cams):
            write_video(ep_dir / f"{cam}.mp4", _render(poses, image_size, i), fps=20)
        n_cup = n_points // 2
        cup = _box_points(rng, n_cup, cup_half)
        bins = [_box_points(rng, (n_points - n_cup) // 2 + (i * ((n_points - n_cup) % 2)), bin_half) + b for i, b in enumerate(BINS)]
        obj = np.zeros((n_frames, n_points, 4), np.float32)
        obj[:, :n_cup, :3] = cup @ np.swapaxes(poses[:, :3, :3], 1, 2) + poses[:, None, :3, 3]
        obj[:, :n_cup, 3] = 1
        obj[:, n_cup : n_cup + len(bins[0]), :3], obj[:, n_cup : n_cup + len(bins[0]), 3] = bins[0], 2
        obj[:, n_cup + len(bins[0]) :, :3], obj[:, n_cup + len(bins[0]) :, 3] = bins[1], 3
        table = np.c_[rng.uniform(-0.3, 0.3, (n_scene_points - n_points, 2)), np.zeros(n_scene_points - n_points)]
        scene = np.concatenate([obj[:, :, :3], np.broadcast_to(table, (n_frames, *table.shape))], axis=1)
        store.write_zarr(dirs["clouds"] / f"{eid}.zarr",
                         {"object_cloud": obj, "scene_cloud": scene.astype(np.float32),
                          "n_valid": np.full(n_frames, n_points, np.int32)},
                         frame_axes={"object_cloud": 1, "scene_cloud": 1})
        rel = np.stack([poses[t + 1] @ np.linalg.inv(poses[t]) for t in range(n_frames - 1)])
        store.write_zarr(dirs["trajectories"] / f"{eid}.zarr", {"poses": poses, "relative": rel},
                         frame_axes={"poses": 1, "relative": 1})
        if tactile:
            grasped = np.arange(n_frames) >= n_frames // 10
            normal = np.where(grasped, 6.0 if heavy else 2.0, 0.0) + rng.normal(0, 0.05, n_frames).clip(0)
            h, w = tactile_hw
            yy, xx = np.mgrid[:h, :w]
            blob = np.exp(-(((yy - h / 2) / (h / 4)) ** 2 + ((xx - w / 2) / (w / 4)) ** 2))
            blob /= blob.sum()
            ff = np.zeros((2, n_frames, 3, h, w), np.float32)
            shear = np.where(grasped, 3.0 if heavy else 0.5, 0.0)
            for p in range(2):
                ff[p, :, 0] = normal[:, None, None] * blob
                ff[p, :, 2] = shear[:, None, None] * blob
            totals = ff.sum(axis=(-1, -2))
            store.write_zarr(dirs["tactile_forces"] / f"{eid}.zarr", {"force_field": ff, "totals": totals},
                             attrs={"cell_mm": 0.4}, frame_axes={"force_field": 2, "totals": 2})
    return dirs


# ----------------------------------------------------------------------------- tiny sizes for tests


def tiny_vit_config():
    from ocra_policy.models.tactile_vit import TactileViTConfig

    return TactileViTConfig(image_size=16, patch_size=8, embed_dim=32, depth=1, num_heads=2,
                            decoder_dim=16, decoder_depth=1, decoder_heads=2)


def write_tiny_tactile_encoder(directory: str | Path, seed: int = 123) -> Path:
    """A randomly initialised tiny TactileViT checkpoint standing in for the pretrained one."""
    import torch

    from ocra_policy.models.tactile_vit import TactileViT

    torch.manual_seed(seed)
    return TactileViT(tiny_vit_config()).save_pretrained(directory)


def tiny_policy_params(tactile_encoder: str | Path, **overrides):
    from ocra_policy.config import PolicyParams

    base = dict(tactile_encoder=str(tactile_encoder), horizon=8, n_action_steps={"default": 4}, n_points=32,
                feature_dim=16, rgb_width=4, rgb_crop=28, unet_dims=(16, 32), step_embed_dim=16)
    return PolicyParams(**{**base, **overrides})


def tiny_train_params(**overrides):
    from ocra_train.config import TrainParams

    base = dict(steps=30, batch_size=16, lr=1e-3, warmup_steps=5, log_every=5, val_every=10,
                checkpoint_every=10, eval_stride=3, threads=1, variants={"default": ["ours"]})
    return TrainParams(**{**base, **overrides})


def build_synthetic_dataset(root: str | Path, task: str = "toy", params=None, **artifact_kwargs) -> Path:
    """Synthetic artifacts under root/data/ and their dataset at root/data/dataset/<task>.zarr."""
    from ocra_train.config import DatasetParams
    from ocra_train.dataset import build_dataset, episode_sources
    from pipeline.formats import list_episodes

    dirs = write_synthetic_artifacts(root, task, **artifact_kwargs)
    params = params or DatasetParams(image_size=32, n_points=64, n_scene_points=96)
    tactile = dirs["tactile_forces"] if dirs["tactile_forces"].is_dir() else None
    sources = episode_sources(list_episodes(dirs["raw"]), dirs["clouds"], dirs["trajectories"], tactile)
    out = Path(root) / "data" / "dataset" / f"{task}.zarr"
    build_dataset(sources, out, params, task)
    return out
