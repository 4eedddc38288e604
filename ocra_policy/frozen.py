"""The frozen policy: two `torch.export` programs, a DDIM loop and the normaliser, no model code.

An export folder (the `export` stage, ocra_train.export) holds, besides the eager policy's
config.json + model.safetensors + normalizer.safetensors:

    encoder.pt2     the observation encoder: the window's tensors -> the U-Net's condition (B, G)
                    (cloud, tactile ViT + ResFiLM, RGB, state and motion encoders; the inputs'
                    normalisation inside)
    denoiser.pt2    the conditional 1-D U-Net: (noisy chunk (B, horizon, A), timestep (B,),
                    condition) -> (B, horizon, A)
    programs.json   file names, sizes and sha256 of both, their inputs, the torch that wrote them,
                    and the check against the eager policy made when they were written

`load_frozen_policy(path)` -> FrozenPolicy, with the interface deploy uses: `predict(window,
seed)`, `actions_to_poses`, `config`. What runs around the programs is plain torch in this
package: the window's conversion (ocra_policy.window, shared with the eager policy), the
inference subset of the cloud, the force fields' resampling to the ViT's grid (the programs see
fixed shapes; only the batch is free, 1..MAX_BATCH), seeded starting noise, DDIM
(ocra_policy.ddim, no diffusers) and the action's unnormalisation. Nothing here imports
ocra_train, diffusers or ocra_policy.policy (the only model-package code it runs is the tactile
input's resampling, models.tactile_encoder.prepare_force_fields); loading refuses any pickled
entry (program_archive).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import torch

from pipeline.actions import actions_to_poses
from ocra_policy.config import PolicyConfig
from ocra_policy.ddim import DDIMSampler
from ocra_policy.models.tactile_encoder import prepare_force_fields
from ocra_policy.models.tactile_vit import TactileViTConfig
from ocra_policy.normalize import Normalizer
from ocra_policy.observation import ACTION, POINT_CLOUD, SCENE_CLOUD, TACTILE
from ocra_policy.program_archive import load_program
from ocra_policy.weights import NORMALIZER_NAME
from ocra_policy.window import eval_point_generator, executed_actions, prepare_window, select_points

PROGRAMS_NAME = "programs.json"
PROGRAMS_SCHEMA = "ocra.frozen_policy/1"
PROGRAM_FILES = {"encoder": "encoder.pt2", "denoiser": "denoiser.pt2"}
MAX_BATCH = 256
# the encoder program's tactile inputs, in place of observation.tactile's force fields
TACTILE_VIT_INPUT = "tactile.vit_input"  # (B, tactile_obs_steps, pads, 3, s, s): prepare_force_fields
TACTILE_TOTALS_INPUT = "tactile.totals"  # (B, tactile_obs_steps, pads, 3 or 5): pad_summary


def vit_config(config: PolicyConfig) -> TactileViTConfig:
    return TactileViTConfig.from_dict(config.tactile_vit) if config.tactile_vit else TactileViTConfig()


def encoder_inputs(config: PolicyConfig, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """prepare_window's tensors -> the encoder program's inputs (fixed shapes but the batch): the
    cloud's inference subset of n_points, the latest tactile_obs_steps force fields resampled."""
    out = {}
    for key in config.input_keys:
        v = batch[key]
        if key in (POINT_CLOUD, SCENE_CLOUD):
            out[key] = select_points(v, config.n_points, eval_point_generator())
        elif key == TACTILE:
            if v.ndim != 6 or v.shape[2] != config.n_pads:
                raise ValueError(f"{TACTILE}: expected (B, n_obs, {config.n_pads}, 3, h, w) force fields, got {tuple(v.shape)}")
            B, S, k = v.shape[0], v.shape[1], config.tactile_obs_steps
            x, totals = prepare_force_fields(v[:, S - k :].flatten(0, 1), config.tactile_cell_mm, vit_config(config),
                                             config.tactile_imprint)
            out[TACTILE_VIT_INPUT] = x.reshape(B, k, *x.shape[1:])
            out[TACTILE_TOTALS_INPUT] = totals.reshape(B, k, *totals.shape[1:])
        else:
            out[key] = v
    return out


class FrozenPolicy:
    """A loaded frozen export; predict() gives the eager policy's actions for the same seed and input."""

    runtime = "frozen"

    def __init__(self, config: PolicyConfig, normalizer: Normalizer, encoder, denoiser, info: dict | None = None) -> None:
        self.config, self.normalizer = config, normalizer
        self.encoder, self.denoiser = encoder, denoiser
        self.sampler = DDIMSampler(config)
        self.info = info or {}

    def sample_chunk(self, batch: Mapping[str, torch.Tensor], generator: torch.Generator,
                     pause_point: Callable[[], None] | None = None) -> torch.Tensor:
        """Full denoised chunk (B, horizon, action_dim) in raw units (DiffusionPolicy.sample_chunk's
        twin); ``pause_point`` is called before each program call (deploy's planner waits there)."""
        c, pause_point = self.config, pause_point or (lambda: None)
        pause_point()
        cond = self.encoder(encoder_inputs(c, batch))
        x = torch.randn((cond.shape[0], c.horizon, c.action_dim), generator=generator)
        for t in self.sampler.timesteps:
            pause_point()
            x = self.sampler.step(self.denoiser(x, t.expand(x.shape[0]), cond), t, x)
        return self.normalizer.unnormalize(ACTION, x)

    def predict(self, observation: Mapping[str, object], seed: int = 0, generator: torch.Generator | None = None,
                pause_point: Callable[[], None] | None = None) -> np.ndarray:
        """Action chunk to execute, (n_action_steps, action_dim) float32 in raw units; a leading
        batch axis gives (B, n_action_steps, action_dim). As DiffusionPolicy.predict."""
        batch, batched = prepare_window(self.config, observation)
        if batch and next(iter(batch.values())).shape[0] > MAX_BATCH:
            raise ValueError(f"the frozen programs take at most {MAX_BATCH} windows per call")
        gen = generator if generator is not None else torch.Generator().manual_seed(seed)
        with torch.inference_mode():
            chunk = self.sample_chunk(batch, gen, pause_point)
        return executed_actions(chunk, self.config, batched)

    def actions_to_poses(self, T_world_object_now, actions) -> tuple[np.ndarray, np.ndarray]:
        """Target object poses (n, 4, 4) and grip forces (n,) for a predicted chunk."""
        return actions_to_poses(T_world_object_now, actions, self.config.action_mode)


def read_programs_info(path: str | Path) -> dict:
    """programs.json of an export folder, checked; FileNotFoundError when the export has none."""
    info_path = Path(path) / PROGRAMS_NAME
    if not info_path.is_file():
        raise FileNotFoundError(f"{info_path}: missing; this export has no frozen programs "
                                "(re-run the export stage: `dvc repro export`)")
    try:
        info = json.loads(info_path.read_text())
    except ValueError as e:
        raise ValueError(f"{info_path}: not JSON ({e})") from None
    if info.get("schema") != PROGRAMS_SCHEMA:
        raise ValueError(f"{info_path}: schema is {info.get('schema')!r}, expected {PROGRAMS_SCHEMA!r}")
    missing = sorted(set(PROGRAM_FILES) - set(info.get("programs", {})))
    if missing:
        raise ValueError(f"{info_path}: no entry for program(s) {missing}")
    return info


def load_frozen_policy(path: str | Path) -> FrozenPolicy:
    """An export folder -> FrozenPolicy: json, safetensors and two checked .pt2 files, nothing unpickled."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no exported policy folder (run the export stage)")
    info = read_programs_info(path)
    config = PolicyConfig.load(path)
    normalizer = Normalizer.load(path / NORMALIZER_NAME)
    programs = {}
    for name in PROGRAM_FILES:
        entry = info["programs"][name]
        shapes = [v["shape"] for v in entry["inputs"].values()] if "inputs" in entry else None
        programs[name] = load_program(path / entry["file"], entry.get("sha256"), shapes)
    return FrozenPolicy(config, normalizer, programs["encoder"], programs["denoiser"], info)


def export_bytes(path: str | Path) -> dict[str, int]:
    """Sizes of an export folder: what the frozen runtime loads, and the whole folder."""
    path = Path(path)
    frozen = [*PROGRAM_FILES.values(), PROGRAMS_NAME, "config.json", NORMALIZER_NAME]
    sizes = {p.name: p.stat().st_size for p in path.iterdir() if p.is_file()}
    return {"frozen_bytes": sum(sizes.get(n, 0) for n in frozen), "folder_bytes": sum(sizes.values())}
