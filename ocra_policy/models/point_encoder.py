"""DP3-style point-cloud encoder (Ze et al. 2024): a per-point MLP, max-pool, projection.

Each point is (x, y, z) or (x, y, z, label); the label (1 manipulated, 2.. context objects)
lets the max-pool keep "which object" apart from "where". LayerNorm rather than BatchNorm:
DP3 found it trains more stably with small batches, and it behaves the same at inference.
"""

from __future__ import annotations

import torch
from torch import nn


class PointCloudEncoder(nn.Module):
    """(B, N, in_channels) -> (B, out_dim); invariant to point order and count."""

    def __init__(self, in_channels: int = 4, out_dim: int = 64, hidden: tuple[int, ...] = (64, 128, 256)) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c = in_channels
        for h in hidden:
            layers += [nn.Linear(c, h), nn.LayerNorm(h), nn.ReLU()]
            c = h
        self.in_channels = in_channels
        self.mlp = nn.Sequential(*layers)
        self.projection = nn.Sequential(nn.Linear(c, out_dim), nn.LayerNorm(out_dim))
        self.out_dim = out_dim

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        if points.ndim != 3 or points.shape[-1] != self.in_channels:
            raise ValueError(f"expected (B, N, {self.in_channels}) points, got {tuple(points.shape)}")
        # max() with indices: its backward scatters to the argmax, where amax's backward
        # compares the whole (B, N, C) tensor with the maximum (several times slower on CPU)
        return self.projection(self.mlp(points).max(dim=1).values)
