"""Offline evaluation on held-out episodes: how far predicted action chunks are from the demos.

For every `stride`-th window of the val episodes the policy predicts its chunk through the
same `predict` path deployment uses (raw observations in, raw-unit actions out, seed 0),
and each executed step is compared with the demonstration's action at that step:

    action_trans_err_mm   |translation_pred - translation_true| in mm (per-step motion, or
                          target position with absolute actions)
    action_rot_err_deg    geodesic angle between the predicted and true rotations
    action_force_err_n    |grip force_pred - grip force_true| in newtons
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from pipeline.geometry.se3 import rot6d_to_matrix, rotation_distance_deg
from pipeline.actions import FORCE, ROTATION, TRANSLATION
from ocra_policy.observation import ACTION
from ocra_policy.policy import DiffusionPolicy
from ocra_train.windows import PolicyDataset


def action_errors(pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    """Per-step errors of (..., 10) actions."""
    pred, true = np.asarray(pred, np.float64), np.asarray(true, np.float64)
    return {
        "action_trans_err_mm": 1000.0 * np.linalg.norm(pred[..., TRANSLATION] - true[..., TRANSLATION], axis=-1),
        "action_rot_err_deg": rotation_distance_deg(rot6d_to_matrix(pred[..., ROTATION]), rot6d_to_matrix(true[..., ROTATION])),
        "action_force_err_n": np.abs(pred[..., FORCE] - true[..., FORCE]),
    }


def evaluate_policy(
    policy: DiffusionPolicy, dataset_path: str | Path, stride: int = 1, batch_size: int = 32, split: str = "val"
) -> dict[str, float | int | None]:
    """Mean action errors of `policy` on the `split` episodes of a dataset (None when it has none)."""
    c = policy.config
    ds = PolicyDataset(dataset_path, split, [*c.input_keys, ACTION], c.horizon, c.n_obs_steps, c.n_action_steps)
    rows = torch.arange(0, len(ds), max(1, stride))
    if len(rows) == 0:
        return {"action_trans_err_mm": None, "action_rot_err_deg": None, "action_force_err_n": None, "eval_windows": 0}
    errs: dict[str, list[np.ndarray]] = {}
    start = c.n_obs_steps - 1
    for i, chunk_rows in enumerate(rows.split(batch_size)):
        batch = ds.batch(chunk_rows)
        true = batch.pop(ACTION)[:, start : start + c.n_action_steps].numpy()
        pred = policy.predict({k: v.numpy() for k, v in batch.items()}, seed=i)
        for k, v in action_errors(pred, true).items():
            errs.setdefault(k, []).append(v.ravel())
    out: dict[str, float | int | None] = {k: float(np.mean(np.concatenate(v))) for k, v in errs.items()}
    out["eval_windows"] = int(len(rows))
    return out
