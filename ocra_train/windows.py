"""Training windows over a built dataset (Diffusion Policy's SequenceSampler, in memory).

A window is `horizon` consecutive frames of one episode starting at its first observation
step: observations are its first `n_obs_steps` frames, actions all `horizon` frames. Windows
may start up to n_obs_steps - 1 frames before an episode and end up to n_action_steps - 1
frames after it; those frames repeat the episode's first / last frame (padding), so every
frame is the "current" step of some window and the end of an episode ("stay") is learnt.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from pipeline import store
from ocra_train.dataset import DATASET_SCHEMA, STATS_KEYS, DatasetError
from ocra_policy.normalize import STAT_NAMES, compute_stats
from ocra_policy.observation import ACTION, TACTILE


def window_indices(
    episode_ends: np.ndarray, episodes: Sequence[int], horizon: int, n_obs_steps: int, n_action_steps: int
) -> np.ndarray:
    """(W, horizon) global frame indices of every window of the chosen episodes."""
    starts_of = np.concatenate([[0], episode_ends[:-1]])
    rows = []
    for e in episodes:
        lo, hi = int(starts_of[e]), int(episode_ends[e])
        L = hi - lo
        first, last = -(n_obs_steps - 1), L - horizon + n_action_steps - 1
        for s in range(first, max(first, last) + 1):
            rows.append(lo + np.clip(s + np.arange(horizon), 0, L - 1))
    return np.asarray(rows, dtype=np.int64).reshape(-1, horizon)


def read_stats(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    group = store.open_zarr(path)
    return {k: {s: np.asarray(group[f"stats/{k}/{s}"][...]) for s in STAT_NAMES} for k in STATS_KEYS}


def tactile_totals_stats(path: str | Path, imprint: bool = False, cell_mm: float = 0.4) -> dict[str, np.ndarray]:
    """Statistics of each pad's summary (pads * 3 totals, or 5 with the imprint's spreads:
    models.tactile_encoder.pad_summary) over the TRAIN episodes' frames."""
    group, attrs = open_dataset(path)
    if f"data/{TACTILE}" not in group:
        raise DatasetError(f"{path}: dataset has no '{TACTILE}' (the task has no tactile_forces artifacts)")
    ends = np.asarray(group["meta/episode_ends"][...])
    starts = np.concatenate([[0], ends[:-1]])
    tac = group[f"data/{TACTILE}"]
    if not imprint:  # float64 sums, as before the imprint: the other tasks' normalisers keep their bytes
        totals = [np.asarray(tac[starts[e] : ends[e]], np.float64).sum(axis=(-1, -2)) for e in attrs["train_episodes"]]
        return compute_stats(np.concatenate(totals).reshape(-1, int(np.prod(tac.shape[1:3]))))
    from ocra_policy.models.tactile_encoder import pad_summary

    rows = [pad_summary(torch.from_numpy(np.asarray(tac[starts[e] : ends[e]], np.float32)), cell_mm, True).double()
            for e in attrs["train_episodes"]]
    return compute_stats(torch.cat(rows).flatten(1).numpy())


def open_dataset(path: str | Path):
    group = store.open_zarr(path)
    attrs = dict(group.attrs)
    if attrs.get("schema") != DATASET_SCHEMA:
        raise DatasetError(f"{path}: not an ocra dataset (schema {attrs.get('schema')!r}); run the dataset stage")
    return group, attrs


class PolicyDataset:
    """Windows of one split, arrays held in memory as tensors; `batch(rows)` gathers a batch."""

    def __init__(
        self,
        path: str | Path,
        split: str,
        keys: Sequence[str],
        horizon: int,
        n_obs_steps: int,
        n_action_steps: int,
        share: PolicyDataset | None = None,
    ) -> None:
        """`share`: another split of the same dataset whose in-memory arrays this one reuses."""
        group, self.attrs = open_dataset(path)
        if split not in ("train", "val", "all"):
            raise ValueError(f"split must be train, val or all, got {split!r}")
        n_eps = len(self.attrs["episode_ids"])
        self.episodes = list(range(n_eps)) if split == "all" else list(self.attrs[f"{split}_episodes"])
        self.episode_ends = np.asarray(group["meta/episode_ends"][...])
        self.n_obs_steps, self.horizon = n_obs_steps, horizon
        self.obs_keys = [k for k in keys if k != ACTION]
        self.data: dict[str, torch.Tensor] = share.data if share is not None else {}
        for k in [*self.obs_keys, ACTION]:
            if k in self.data:
                continue
            if f"data/{k}" not in group:
                hint = " (the task has no tactile_forces artifacts)" if "tactile" in k else ""
                raise DatasetError(f"{path}: dataset has no '{k}'{hint}; has {self.attrs['keys']}")
            self.data[k] = torch.from_numpy(np.asarray(group[f"data/{k}"][...]))
        self.windows = torch.from_numpy(
            window_indices(self.episode_ends, self.episodes, horizon, n_obs_steps, n_action_steps)
        )

    def __len__(self) -> int:
        return len(self.windows)

    def frames(self) -> torch.Tensor:
        """Global indices of the split's frames (for caching per-frame features)."""
        starts = np.concatenate([[0], self.episode_ends[:-1]])
        return torch.from_numpy(np.concatenate([np.arange(starts[e], self.episode_ends[e]) for e in self.episodes]))

    def batch(self, rows: torch.Tensor, extra: dict[str, torch.Tensor] | None = None) -> dict[str, torch.Tensor]:
        """Windows `rows` -> obs (B, n_obs_steps, ...) per key and action (B, horizon, A).

        `extra` maps keys to per-frame tensors indexed by global frame (e.g. cached features)."""
        idx = self.windows[rows]
        obs_idx = idx[:, : self.n_obs_steps]
        out = {k: self.data[k][obs_idx] for k in self.obs_keys}
        for k, v in (extra or {}).items():
            out[k] = v[obs_idx]
        out[ACTION] = self.data[ACTION][idx]
        return out

    def current_frames(self) -> torch.Tensor:
        """Global index of each window's current (last observed) frame."""
        return self.windows[:, self.n_obs_steps - 1]
