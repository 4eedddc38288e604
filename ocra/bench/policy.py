"""`ocra bench policy`: time one action chunk of the full method at its default sizes.

Full method = object cloud + pretrained-architecture tactile ViT on both pads + ResFiLM,
n_obs_steps observations in, DDIM with `policy.num_inference_steps` (10) steps out, through
the public `predict` (input conversion and unnormalisation included). Random weights (the
cost does not depend on their values); the ViT architecture is the pretrained one's when
models/tactile_encoder exists, else TactileViT's default. Threads: 2 (the target machine's
cores) unless OCRA_BENCH_THREADS says otherwise.

The same policy is also frozen (ocra_policy.freeze: the encoder and U-Net as torch.export
programs, DDIM in plain torch) and timed on the same windows and seeds, interleaved with the
eager one so both see the same machine load: ``frozen_chunk_ms_*``, the load time of the frozen
export (``frozen_load_s``, in a process that has loaded one before: the deserialiser's imports
excluded), its size and the largest action difference from the eager policy.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np


def _policy_and_observation(seed: int = 0):
    import torch

    from ocra_policy.config import PolicyParams
    from ocra_policy.models.tactile_vit import TactileViTConfig
    from ocra_policy.normalize import Normalizer, compute_stats
    from ocra_policy.observation import ACTION, MOTION, POINT_CLOUD, STATE, TACTILE, TACTILE_TOTALS
    from ocra_policy.policy import DiffusionPolicy

    p = PolicyParams()
    vit = TactileViTConfig()
    pretrained = Path(p.tactile_encoder) / "config.json"
    if pretrained.is_file():  # time the architecture the pipeline actually pretrained
        vit = TactileViTConfig.from_dict(json.loads(pretrained.read_text()))
    cfg = p.checkpoint_config("default", "ours", tactile_vit=vit.to_dict())
    rng = np.random.default_rng(seed)
    dims = {ACTION: 10, STATE: 9, POINT_CLOUD: 4, MOTION: 9, TACTILE_TOTALS: 6}
    stats = {k: compute_stats(rng.normal(size=(64, d))) for k, d in dims.items()}
    norm = Normalizer.from_stats(stats, {k: "min_max" for k in dims}, {POINT_CLOUD: [3]}, pinned=[ACTION])
    torch.manual_seed(seed)
    policy = DiffusionPolicy(cfg, norm).eval()
    S = cfg.n_obs_steps
    obs = {
        POINT_CLOUD: np.concatenate([rng.normal(size=(S, 512, 3)), rng.integers(1, 3, (S, 512, 1))], -1).astype(np.float32),
        TACTILE: (rng.random((S, 2, 3, 60, 80)) * 0.01).astype(np.float32),  # 240x320 pad at 0.4 mm cells
        STATE: rng.normal(size=(S, 9)).astype(np.float32),
    }
    return policy, obs


def _time_chunks(policies: dict, obs, n: int) -> dict[str, list[float]]:
    """Milliseconds per predict() for each policy, interleaved call by call, after a warm-up."""
    for policy in policies.values():
        for _ in range(3):  # warm-up: first calls allocate and pick kernels
            policy.predict(obs, seed=0)
    times = {name: [] for name in policies}
    for i in range(n):
        for name, policy in policies.items():
            t0 = time.perf_counter()
            policy.predict(obs, seed=i)
            times[name].append((time.perf_counter() - t0) * 1000.0)
    return times


def _freeze(policy, folder: Path):
    """An export folder of `policy` with its frozen programs -> (frozen policy, its load time in s)."""
    from ocra_policy.freeze import freeze_policy
    from ocra_policy.frozen import load_frozen_policy
    from ocra_policy.weights import NORMALIZER_NAME, WEIGHTS_NAME, save_weights

    folder.mkdir(parents=True)
    policy.config.save(folder)
    save_weights(policy, folder / WEIGHTS_NAME)
    policy.normalizer.save(folder / NORMALIZER_NAME)
    freeze_policy(policy, folder)  # loads it once: the timed load below is a warm process's
    t0 = time.perf_counter()
    frozen = load_frozen_policy(folder)
    return frozen, time.perf_counter() - t0


def bench_policy(quick: bool = False) -> dict[str, float]:
    import tempfile

    import torch

    from ocra_policy.frozen import export_bytes

    threads = int(os.environ.get("OCRA_BENCH_THREADS", "2"))
    torch.set_num_threads(threads)
    policy, obs = _policy_and_observation()
    with tempfile.TemporaryDirectory() as tmp:
        frozen, load_s = _freeze(policy, Path(tmp) / "ours")
        sizes = export_bytes(Path(tmp) / "ours")
    diff = max(float(np.abs(frozen.predict(obs, seed=s) - policy.predict(obs, seed=s)).max()) for s in range(3))
    times = _time_chunks({"eager": policy, "frozen": frozen}, obs, 15 if quick else 60)
    return {
        "chunk_ms_p50": float(np.percentile(times["eager"], 50)),
        "chunk_ms_p95": float(np.percentile(times["eager"], 95)),
        "frozen_chunk_ms_p50": float(np.percentile(times["frozen"], 50)),
        "frozen_chunk_ms_p95": float(np.percentile(times["frozen"], 95)),
        "frozen_max_abs_action_diff": diff,
        "frozen_load_s": load_s,
        "frozen_bytes": sizes["frozen_bytes"],
        "threads": threads,
        "ddim_steps": policy.config.num_inference_steps,
        "params_m": sum(p.numel() for p in policy.parameters()) / 1e6,
    }
