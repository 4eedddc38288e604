"""An observation window in, the executed actions out: the conversions both policy runtimes share.

The eager policy (ocra_policy.policy.DiffusionPolicy) and the frozen one
(ocra_policy.frozen.FrozenPolicy) take the same window and return the same actions because
they convert through these functions, not through two copies of them:

- `prepare_window`: numpy/tensor window (n_obs_steps, ...) or batch (B, n_obs_steps, ...) ->
  batched tensors, RGB resized to the policy's image size;
- `select_points`: a cloud of any size -> the `n_points` the encoder sees (the fixed subset
  at inference; repeats when there are fewer);
- `executed_actions`: the denoised chunk -> the `n_action_steps` actions from the current
  (last observed) step on (Diffusion Policy's convention).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from ocra_policy.config import PolicyConfig
from ocra_policy.observation import IMAGE_PREFIX, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, TACTILE_FEATURES, resize_rgb

# trailing dims of one observation step per key (images: 3)
STEP_NDIM = {POINT_CLOUD: 2, SCENE_CLOUD: 2, TACTILE: 4, STATE: 1, TACTILE_FEATURES: 1}
# the seed of the fixed point subset used at inference (training draws a fresh one per batch)
EVAL_POINT_SEED = 0


def prepare_window(config: PolicyConfig, observation: Mapping[str, object]) -> tuple[dict[str, torch.Tensor], bool]:
    """numpy/tensor window (n_obs, ...) or batch (B, n_obs, ...) -> batched tensors; True if batched."""
    out, batched = {}, None
    for key in config.input_keys:
        if key not in observation:
            raise KeyError(f"observation window lacks '{key}' (variant {config.variant} needs {config.input_keys})")
        v = observation[key]
        step_ndim = 3 if key.startswith(IMAGE_PREFIX) else STEP_NDIM[key]
        arr = v.numpy() if isinstance(v, torch.Tensor) else np.asarray(v)
        if arr.ndim == step_ndim + 1:
            arr, is_batched = arr[None], False
        elif arr.ndim == step_ndim + 2:
            is_batched = True
        else:
            raise ValueError(f"{key}: expected (n_obs_steps, ...) with {step_ndim} step dims, got {arr.shape}")
        if arr.shape[1] != config.n_obs_steps:
            raise ValueError(f"{key}: {arr.shape[1]} observation steps, the policy takes {config.n_obs_steps}")
        batched = is_batched if batched is None else batched
        if key.startswith(IMAGE_PREFIX):
            out[key] = torch.from_numpy(np.ascontiguousarray(resize_rgb(arr, config.image_size)))
        else:
            out[key] = torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float32))
    return out, bool(batched)


def select_points(points: torch.Tensor, n: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, S, N, C) -> (B, S, n, C): a random subset of n points (drawn from `generator`), or
    the points repeated when N < n (max-pooling is unchanged by duplicates)."""
    N = points.shape[2]
    if N > n:
        return points[:, :, torch.randperm(N, generator=generator)[:n]]
    if N < n:
        return points[:, :, torch.arange(n) % N]
    return points


def eval_point_generator() -> torch.Generator:
    """The generator of the inference subset: the same points for the same cloud, every call."""
    return torch.Generator().manual_seed(EVAL_POINT_SEED)


def executed_actions(chunk: torch.Tensor, config: PolicyConfig, batched: bool) -> np.ndarray:
    """Denoised chunk (B, horizon, action_dim) -> (B, n_action_steps, action_dim) float32, or
    (n_action_steps, action_dim) for an unbatched window."""
    start = config.n_obs_steps - 1
    acts = chunk[:, start : start + config.n_action_steps].numpy().astype(np.float32)
    return acts if batched else acts[0]
