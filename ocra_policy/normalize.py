"""Per-key affine normalisation (x * scale + offset) computed from dataset statistics.

min_max maps each feature's train range to [-1, 1] (Diffusion Policy: actions must land in
the range where the sampler clips); mean_std gives zero mean and unit variance. A feature
that barely varies (range or std below EPS) is only centred: dividing by ~0 would blow up
noise. Features listed as `pinned` (e.g. a constant action dimension such as the z part of a
yaw-only 6D rotation) instead get a huge scale, so that whatever the model outputs there
unnormalises to the constant: with scale 1, a denoiser's residual error of +-0.3 in that
dimension would come back as +-0.3 in raw units (tens of degrees for a rotation). Saved as
safetensors (`<key>/scale`, `<key>/offset`, modes in the metadata), so
loading never unpickles.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import torch

Mode = Literal["min_max", "mean_std"]
EPS = 1e-4
STAT_NAMES = ("min", "max", "mean", "std")


def compute_stats(x: np.ndarray) -> dict[str, np.ndarray]:
    """min / max / mean / std of the last axis' features over every other axis."""
    flat = np.asarray(x, dtype=np.float64).reshape(-1, x.shape[-1])
    return {
        "min": flat.min(0).astype(np.float32),
        "max": flat.max(0).astype(np.float32),
        "mean": flat.mean(0).astype(np.float32),
        "std": flat.std(0).astype(np.float32),
    }


def _affine(stats: Mapping[str, np.ndarray], mode: Mode, pin_flat: bool = False) -> tuple[np.ndarray, np.ndarray]:
    if mode == "min_max":
        lo, hi = np.asarray(stats["min"], np.float64), np.asarray(stats["max"], np.float64)
        rng = hi - lo
        flat = rng < EPS
        scale = np.where(flat, 2.0 / EPS if pin_flat else 1.0, 2.0 / np.where(flat, 1.0, rng))
        offset = -scale * (hi + lo) / 2  # centre -> 0
    elif mode == "mean_std":
        mean, std = np.asarray(stats["mean"], np.float64), np.asarray(stats["std"], np.float64)
        flat = std < EPS
        scale = np.where(flat, 1.0, 1.0 / np.where(flat, 1.0, std))
        offset = -scale * mean
    else:
        raise ValueError(f"unknown normalisation mode {mode!r}")
    return scale.astype(np.float32), offset.astype(np.float32)


class Normalizer:
    """Holds scale/offset tensors per key; `normalize(key, x)` works on (..., features)."""

    def __init__(self, scale: Mapping[str, torch.Tensor], offset: Mapping[str, torch.Tensor], modes: Mapping[str, str]):
        self.scale = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in scale.items()}
        self.offset = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in offset.items()}
        self.modes = dict(modes)

    @classmethod
    def from_stats(
        cls,
        stats: Mapping[str, Mapping[str, np.ndarray]],
        modes: Mapping[str, Mode],
        identity_features: Mapping[str, list[int]] | None = None,
        pinned: Sequence[str] = (),
    ) -> Normalizer:
        """identity_features[key]: feature indices left untouched (e.g. a point cloud's label);
        pinned: keys whose constant features unnormalise to exactly their constant (outputs)."""
        scale, offset = {}, {}
        for key, mode in modes.items():
            if key not in stats:
                raise KeyError(f"no statistics for '{key}' (have {sorted(stats)})")
            s, o = _affine(stats[key], mode, pin_flat=key in pinned)
            for i in (identity_features or {}).get(key, []):
                s[i], o[i] = 1.0, 0.0
            scale[key], offset[key] = torch.from_numpy(s), torch.from_numpy(o)
        return cls(scale, offset, modes)

    def __contains__(self, key: str) -> bool:
        return key in self.scale

    def normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        return x * self.scale[key] + self.offset[key]

    def unnormalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        return (x - self.offset[key]) / self.scale[key]

    def tensors(self) -> dict[str, torch.Tensor]:
        out = {}
        for k in self.scale:
            out[f"{k}/scale"] = self.scale[k].contiguous()
            out[f"{k}/offset"] = self.offset[k].contiguous()
        return out

    def save(self, path: str | Path) -> Path:
        from safetensors.torch import save_file

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        save_file(self.tensors(), str(path), metadata={"modes": json.dumps(self.modes, sort_keys=True)})
        return path

    @classmethod
    def load(cls, path: str | Path) -> Normalizer:
        from safetensors import safe_open

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing normaliser statistics")
        with safe_open(str(path), framework="pt") as f:
            modes = json.loads((f.metadata() or {}).get("modes", "{}"))
            tensors = {k: f.get_tensor(k) for k in f.keys()}
        scale = {k: tensors[f"{k}/scale"] for k in modes}
        offset = {k: tensors[f"{k}/offset"] for k in modes}
        return cls(scale, offset, modes)
