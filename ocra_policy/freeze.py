"""Freezing an eager DiffusionPolicy into the frozen export's programs (ocra_policy.frozen).

    info = freeze_policy(policy, export_dir)    # encoder.pt2, denoiser.pt2, programs.json

Each network is traced once with `torch.export` (non-strict, in eval mode, without autograd)
on an example window of batch 2 with the batch dimension left free (1..MAX_BATCH; a batch of
1 would be specialised into the program), every other shape fixed by the config. The files
are written without sample inputs or stack traces (ocra_policy.program_archive), then loaded
back the way deploy loads them and compared with the eager policy's `predict` on example
windows and seeds; the largest difference goes into programs.json, and an export that
differs by more than `tolerance` is refused.

Used by the export stage (ocra_train.export) and by ocra_policy.random_export.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ocra_policy.config import PolicyConfig
from ocra_policy.frozen import (
    MAX_BATCH, PROGRAM_FILES, PROGRAMS_NAME, PROGRAMS_SCHEMA, TACTILE_TOTALS_INPUT, TACTILE_VIT_INPUT,
    encoder_inputs, load_frozen_policy,
)
from ocra_policy.observation import POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE
from ocra_policy.program_archive import freeze_program, sha256
from ocra_policy.window import prepare_window

TOLERANCE = 1e-5  # largest allowed |frozen - eager| action difference, raw units (m, N)
CHECK_SEEDS = (0, 1, 2)


class ObservationEncoder(nn.Module):
    """What encoder.pt2 holds: `encoder_inputs(...)` -> the U-Net's condition, through the eager
    policy's own encode_observation (so both runtimes run the same layers)."""

    def __init__(self, policy: nn.Module) -> None:
        super().__init__()
        self.policy = policy

    def forward(self, inputs: dict[str, torch.Tensor]) -> torch.Tensor:
        features = None
        if TACTILE_VIT_INPUT in inputs:
            x, totals = inputs[TACTILE_VIT_INPUT], inputs[TACTILE_TOTALS_INPUT]
            features = self.policy.tactile_encoder.features(x.flatten(0, 1), totals.flatten(0, 1))
        rest = {k: v for k, v in inputs.items() if k not in (TACTILE_VIT_INPUT, TACTILE_TOTALS_INPUT)}
        return self.policy.encode_observation(rest, tactile_features=features)


def example_window(config: PolicyConfig, normalizer, seed: int = 0, batch: int | None = None,
                   n_points: int | None = None, field_hw: tuple[int, int] = (30, 40)) -> dict[str, np.ndarray]:
    """A random observation window of the policy's inputs, in the normaliser's ranges (clouds
    and state), with `n_points` points (default 2 * config.n_points: the subset is drawn) and
    force fields of `field_hw` cells; `batch` adds a leading batch axis."""
    rng = np.random.default_rng(seed)
    lead = (batch,) if batch else ()
    S, n = config.n_obs_steps, n_points or 2 * config.n_points

    def in_range(key: str, shape: tuple) -> np.ndarray:  # uniform over the span normalised to [-1, 1]
        u = rng.uniform(-1, 1, shape)
        return ((u - normalizer.offset[key].numpy()) / normalizer.scale[key].numpy()).astype(np.float32)

    out = {}
    for key in config.input_keys:
        if key == POINT_CLOUD:
            pts = in_range(key, (*lead, S, n, 4))
            pts[..., 3] = rng.integers(1, 3, pts.shape[:-1])  # labels: manipulated / context
            out[key] = pts
        elif key == SCENE_CLOUD:
            out[key] = in_range(key, (*lead, S, n, 3))
        elif key == STATE:
            out[key] = in_range(key, (*lead, S, config.state_dim))
        elif key == TACTILE:
            out[key] = (rng.random((*lead, S, config.n_pads, 3, *field_hw)) * 0.02).astype(np.float32)
        else:  # observation.images.<cam>
            out[key] = rng.integers(0, 256, (*lead, S, config.image_size, config.image_size, 3), dtype=np.uint8)
    return out


def _export(module: nn.Module, args: tuple, dynamic_shapes) -> torch.export.ExportedProgram:
    with torch.no_grad():
        return torch.export.export(module, args, dynamic_shapes=dynamic_shapes, strict=False)


def trace_programs(policy) -> tuple[dict[str, torch.export.ExportedProgram], dict[str, dict]]:
    """The encoder and denoiser programs of an eager policy (batch 1..MAX_BATCH), and their inputs' shapes."""
    policy.eval()
    c = policy.config
    batch, _ = prepare_window(c, example_window(c, policy.normalizer, batch=2))
    inputs = encoder_inputs(c, batch)
    dim = torch.export.Dim("batch", min=1, max=MAX_BATCH)
    encoder = _export(ObservationEncoder(policy), (inputs,), ({k: {0: dim} for k in inputs},))
    with torch.no_grad():
        cond = encoder.module()(inputs)
    noisy = torch.zeros((2, c.horizon, c.action_dim))
    t = torch.full((2,), c.num_train_timesteps - 1, dtype=torch.long)
    denoiser = _export(policy.unet, (noisy, t, cond), ({0: dim}, {0: dim}, {0: dim}))
    shapes = {"encoder": _shapes(inputs), "denoiser": _shapes({"sample": noisy, "timestep": t, "global_cond": cond})}
    return {"encoder": encoder, "denoiser": denoiser}, shapes


def _shapes(tensors: dict[str, torch.Tensor]) -> dict[str, dict]:
    return {k: {"shape": ["B", *v.shape[1:]], "dtype": str(v.dtype).removeprefix("torch.")} for k, v in tensors.items()}


def max_action_difference(eager, frozen, windows: list[dict], seeds=CHECK_SEEDS) -> float:
    """Largest |frozen - eager| over windows x seeds, raw action units."""
    diffs = [np.abs(frozen.predict(w, seed=s) - eager.predict(w, seed=s)).max() for w in windows for s in seeds]
    return float(max(diffs))


def freeze_policy(policy, directory: str | Path, tolerance: float = TOLERANCE) -> dict:
    """Write encoder.pt2, denoiser.pt2 and programs.json of `policy` into `directory` (an export
    folder that already holds config.json and normalizer.safetensors), check them, return the info."""
    directory = Path(directory)
    c = policy.config
    programs, shapes = trace_programs(policy)
    info = {"schema": PROGRAMS_SCHEMA, "torch": torch.__version__, "batch": [1, MAX_BATCH], "programs": {}}
    for name, program in programs.items():
        data = freeze_program(program)
        (directory / PROGRAM_FILES[name]).write_bytes(data)
        info["programs"][name] = {"file": PROGRAM_FILES[name], "bytes": len(data), "sha256": sha256(data),
                                  "inputs": shapes[name]}
    (directory / PROGRAMS_NAME).write_text(json.dumps(info, indent=2) + "\n")
    # the check: loaded as deploy loads it, against the eager policy; clouds larger and smaller
    # than n_points (the subset and the repeat), one window per field size
    windows = [example_window(c, policy.normalizer, seed=s, n_points=n, field_hw=hw)
               for s, n, hw in ((10, None, (30, 40)), (11, max(1, c.n_points // 2), (64, 64)))]
    diff = max_action_difference(policy, load_frozen_policy(directory), windows)
    if not diff <= tolerance:
        raise ValueError(f"{directory}: the frozen programs' actions differ from the eager policy's by {diff:.3g} "
                         f"(> {tolerance:g}); not exported")
    info["check"] = {"max_abs_action_diff": diff, "windows": len(windows), "seeds": list(CHECK_SEEDS),
                     "tolerance": tolerance}
    (directory / PROGRAMS_NAME).write_text(json.dumps(info, indent=2) + "\n")
    return info
