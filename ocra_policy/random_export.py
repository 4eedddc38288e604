"""A randomly initialised export (config.json + safetensors + normaliser + frozen programs), for
smoke runs and tests.

It has the exact layout the export stage writes (`load_policy` reads the eager part,
`load_frozen_policy` the frozen programs), with plausible normalisation statistics, so the
deploy loop, `ocra deploy` and the benchmarks run end to end without a trained model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_random_policy(directory: str | Path, seed: int = 0, programs: bool = True, **config) -> Path:
    """A randomly initialised, exported (config.json + safetensors) policy: object cloud + state
    by default, small sizes through ``config`` (PolicyConfig fields). For tests and timing.
    ``programs``: also freeze it (encoder.pt2, denoiser.pt2, programs.json: ocra_policy.freeze)."""
    import torch

    from ocra_policy.weights import NORMALIZER_NAME, WEIGHTS_NAME, save_weights
    from ocra_policy.config import PolicyConfig
    from ocra_policy.normalize import Normalizer, compute_stats
    from ocra_policy.observation import ACTION, MOTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE_TOTALS
    from ocra_policy.models.tactile_encoder import summary_size
    from ocra_policy.policy import DiffusionPolicy

    cfg = PolicyConfig(**{"tactile": "none", "task": "stack", **config})
    rng = np.random.default_rng(seed)
    act = rng.normal(0, 0.002, (256, 10))
    act[:, 3:9] = np.array([1, 0, 0, 0, 1, 0]) + rng.uniform(-0.01, 0.01, (256, 6))
    act[:, 9] = rng.uniform(4, 8, 256)
    pts = np.c_[rng.uniform([-0.3, -0.2, 0], [0.3, 0.3, 0.2], (256, 3)), rng.integers(1, 3, (256, 1))]
    state = np.c_[rng.uniform([-0.3, -0.2, 0], [0.3, 0.3, 0.2], (256, 3)), np.tile([1, 0, 0, 0, 1, 0], (256, 1))]
    motion = act[:, :9]  # per-step object motion between observations, same layout as the action's pose part
    # per-pad summaries: (normal, shear) totals in newtons, and the imprint's spreads (pad_summary)
    totals = rng.uniform(0, 8, (256, summary_size(cfg.tactile_imprint) * cfg.n_pads))
    stats = {ACTION: compute_stats(act), STATE: compute_stats(state), POINT_CLOUD: compute_stats(pts),
             SCENE_CLOUD: compute_stats(pts[:, :3]), MOTION: compute_stats(motion), TACTILE_TOTALS: compute_stats(totals)}
    modes = {k: "min_max" for k in stats}
    norm = Normalizer.from_stats(stats, modes, {POINT_CLOUD: [3]})
    torch.manual_seed(seed)
    policy = DiffusionPolicy(cfg, norm)
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    cfg.save(d)
    save_weights(policy, d / WEIGHTS_NAME)
    norm.save(d / NORMALIZER_NAME)
    if programs:
        from ocra_policy.freeze import freeze_policy

        freeze_policy(policy, d)
    return d
