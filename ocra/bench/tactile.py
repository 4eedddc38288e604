"""`ocra bench tactile`: DIS + force-model throughput at 240x320, and MAE pretraining throughput.

    pad_frames_per_s   DIS (tactile_flow defaults) + cell pooling + U-Net (trained weights from
                       models/tactile_force when present, else random) per pad-frame
    mae_images_per_s   ViT-tiny MAE training steps (64x64, patch 8, batch 64, AdamW)

Targets: >= 20 pad-frames/s and >= 50 images/s on 2 cores. The particle images are synthetic
(Gaussian dots moved by a smooth field) so the benchmark needs neither the simulator nor a
corpus. The MAE figure imports the tactile ViT lazily (a benchmark, not library code). The default
is one thread (one core: the targets are met on one of the two); OCRA_BENCH_THREADS=2 uses both,
which helps on an idle machine and hurts badly on a shared one (torch's thread pool
oversubscribed: 28 ms instead of 6 ms per U-Net call measured at load 3).
"""

from __future__ import annotations

import time

import numpy as np

from pipeline.tactile.config import TactileFlowParams
from pipeline.tactile.flow import make_dis, pool_flow


def _dots(rng: np.random.Generator, xy: np.ndarray, H: int, W: int) -> np.ndarray:
    img = np.full((H, W), 18.0, np.float32)
    ix, iy = np.rint(xy[:, 0]).astype(int), np.rint(xy[:, 1]).astype(int)
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            x, y = ix + dx, iy + dy
            ok = (x >= 0) & (x < W) & (y >= 0) & (y < H)
            w = 160 * np.exp(-((x - xy[:, 0]) ** 2 + (y - xy[:, 1]) ** 2) / 2.0)
            np.add.at(img, (y[ok], x[ok]), w[ok])
    img += rng.normal(0, 1.5, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def synthetic_pair(H: int = 240, W: int = 320, n: int = 4000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    xy = np.stack([rng.uniform(0, W, n), rng.uniform(0, H, n)], 1)
    r2 = ((xy[:, 0] - W / 2) ** 2 + (xy[:, 1] - H / 2) ** 2) / (60.0**2)
    move = np.stack([3 * np.exp(-r2), 1.5 * np.exp(-r2)], 1)
    return _dots(rng, xy, H, W), _dots(rng, xy + move, H, W)


def _force_model(cell_mm: float):
    from pathlib import Path

    from pipeline.tactile.force_model import UNet, UNetConfig, UNetForceModel

    d = Path("models/tactile_force")
    if (d / "model.safetensors").is_file():
        return UNetForceModel.load(d), True
    return UNetForceModel(UNet(UNetConfig(cell_mm=cell_mm))), False


def bench_pad_frames(quick: bool = False, threads: int = 2) -> dict:
    import cv2
    import torch

    cv2.setNumThreads(threads)
    torch.set_num_threads(threads)
    ref, img = synthetic_pair()
    dis = make_dis(TactileFlowParams())
    model, trained = _force_model(0.8)
    n = 10 if quick else 40
    for _ in range(2):
        model.predict(pool_flow(dis.calc(ref, img, None), 8))
    t_dis = t_net = 0.0
    for _ in range(n):
        t0 = time.perf_counter()
        f = dis.calc(ref, img, None)
        t1 = time.perf_counter()
        model.predict(pool_flow(f, 8))
        t2 = time.perf_counter()
        t_dis, t_net = t_dis + t1 - t0, t_net + t2 - t1
    return {"pad_frames_per_s": n / (t_dis + t_net), "dis_ms": 1000 * t_dis / n, "force_model_ms": 1000 * t_net / n,
            "force_model_trained": trained}


def bench_mae(quick: bool = False, threads: int = 2, batch: int = 64) -> dict:
    import torch

    from ocra_policy.models.tactile_vit import TactileViT, TactileViTConfig

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = TactileViT(TactileViTConfig())
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    x = torch.randn(batch, 3, 64, 64)
    steps = 3 if quick else 10

    def step():
        loss, _, _ = model.mae_loss(x)
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return {"mae_images_per_s": steps * batch / (time.perf_counter() - t0)}


def bench_tactile(quick: bool = False) -> dict:
    """Both figures; threads per process from OCRA_BENCH_THREADS (default 1, see the module doc)."""
    import os

    threads = int(os.environ.get("OCRA_BENCH_THREADS", "1"))
    out = bench_pad_frames(quick, threads)
    out.update(bench_mae(quick, threads))
    out["threads"] = threads
    return out
