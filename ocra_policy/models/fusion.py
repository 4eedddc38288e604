"""Fusing the object-cloud feature with the tactile feature.

ResFiLM: f_oc = f_pc + alpha * (gamma(f_pc) * f_t + beta(f_pc)). The cloud feature modulates
the tactile one (FiLM), and the result enters as a residual scaled by a learnable alpha that
starts at 0: at initialisation the policy is exactly the vision-only one, and touch is mixed
in only as far as it lowers the loss (it cannot disturb early training with untrained
tactile features). Concat is the ablation (`policy.fusion: concat`).
"""

from __future__ import annotations

import torch
from torch import nn


class ResFiLMFusion(nn.Module):
    """`per_channel`: alpha is a vector (one gate per feature channel, all 0 at init)."""

    def __init__(self, dim: int, per_channel: bool = False) -> None:
        super().__init__()
        self.gamma = nn.Linear(dim, dim)
        self.beta = nn.Linear(dim, dim)
        self.alpha = nn.Parameter(torch.zeros(dim if per_channel else 1))
        self.out_dim = dim

    def forward(self, f_pc: torch.Tensor, f_t: torch.Tensor) -> torch.Tensor:
        if f_pc.shape != f_t.shape:
            raise ValueError(f"ResFiLM needs equal feature shapes, got {tuple(f_pc.shape)} and {tuple(f_t.shape)}")
        return f_pc + self.alpha * (self.gamma(f_pc) * f_t + self.beta(f_pc))


class ConcatFusion(nn.Module):
    def __init__(self, dim_pc: int, dim_t: int) -> None:
        super().__init__()
        self.out_dim = dim_pc + dim_t

    def forward(self, f_pc: torch.Tensor, f_t: torch.Tensor) -> torch.Tensor:
        return torch.cat([f_pc, f_t], dim=-1)


def make_fusion(kind: str, dim: int, per_channel_alpha: bool = False) -> nn.Module:
    if kind == "resfilm":
        return ResFiLMFusion(dim, per_channel_alpha)
    if kind == "concat":
        return ConcatFusion(dim, dim)
    raise ValueError(f"unknown fusion {kind!r}; use resfilm or concat")
