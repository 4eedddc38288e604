"""Keyframe-focused sampling: the training windows where the demonstration departs from the
motion so far are drawn more often (`train.keyframe_repeat`, off by default).

Why: the policy sees the object's last two poses, so on almost every window it can lower its
loss by carrying on the motion it sees, the "copycat" shortcut of behaviour cloning (Wen et al.,
"Fighting Copycat Agents in Behavioral Cloning from Observation Histories", NeurIPS 2020). What
that shortcut cannot give is where the motion changes, and that is where a task decides: Texture
Sort's side, which only touch can tell, is chosen in the windows after the lift where the prism
is still and the chunk then carries it sideways, about 8 of a demonstration's 93. Following Keyframe-
Focused Visual Imitation Learning (Wen et al., ICML 2021), which up-weights the samples whose
action the history predicts worst, each window gets a surprise: the distance between the
demonstrated chunk's translation and the observed velocity carried on for as many steps. The
train split's windows above `train.keyframe_quantile` of it are drawn `1 + keyframe_repeat`
times an epoch. Everything else about the batches stays as it was, and with repeat 0 the
batches are the same rows as without this module.
"""

from __future__ import annotations

import numpy as np
import torch

from pipeline.actions import TRANSLATION
from ocra_policy.observation import STATE


def window_surprise(state: np.ndarray, windows: np.ndarray, n_obs_steps: int, n_action_steps: int) -> np.ndarray:
    """(W,) metres: per window, |demonstrated translation over the executed steps - the observed
    per-step velocity times their count|. `state` (frames, 9) of the whole dataset, `windows`
    (W, horizon) global frame indices (ocra_train.windows.window_indices; padded frames repeat
    the episode's first or last, so a window at an episode's start sees no velocity)."""
    p = np.asarray(state, np.float64)[:, TRANSLATION]
    now = n_obs_steps - 1
    end = min(now + n_action_steps, windows.shape[1] - 1)
    velocity = p[windows[:, now]] - p[windows[:, max(now - 1, 0)]]
    shown = p[windows[:, end]] - p[windows[:, now]]
    return np.linalg.norm(shown - (end - now) * velocity, axis=1)


def keyframe_rows(surprise: np.ndarray, quantile: float) -> np.ndarray:
    """Rows whose surprise is above the `quantile` of all (strictly, so a split of still windows has none)."""
    if len(surprise) == 0:
        return np.zeros(0, np.int64)
    return np.flatnonzero(surprise > np.quantile(surprise, quantile)).astype(np.int64)


def epoch_rows(n_windows: int, keyframes: np.ndarray, repeat: int) -> torch.Tensor | int:
    """What an epoch draws from: every window once and each keyframe `repeat` more times, or,
    with nothing repeated, just the count (the batches of a run without keyframes)."""
    if repeat <= 0 or len(keyframes) == 0:
        return n_windows
    extra = np.tile(np.asarray(keyframes, np.int64), repeat)
    return torch.from_numpy(np.concatenate([np.arange(n_windows, dtype=np.int64), extra]))


def training_epoch_rows(group, windows: torch.Tensor, n_obs_steps: int, n_action_steps: int,
                        quantile: float, repeat: int) -> tuple[torch.Tensor | int, int]:
    """(what `_batch_rows` draws from, the number of keyframes) for the train split's `windows`
    of the dataset zarr `group`."""
    if repeat <= 0:
        return len(windows), 0
    surprise = window_surprise(np.asarray(group[f"data/{STATE}"][...]), windows.numpy(), n_obs_steps, n_action_steps)
    rows = keyframe_rows(surprise, quantile)
    return epoch_rows(len(windows), rows, repeat), len(rows)
