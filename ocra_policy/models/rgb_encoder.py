"""The DP (RGB) baseline's image encoder: Diffusion Policy's recipe, with a width parameter.

The recipe (Chi et al. 2023, via robomimic): a ResNet-18 trunk trained from scratch with every
BatchNorm replaced by GroupNorm (channels / 16 groups; batch statistics and EMA weights do not
mix), its global average pool and classifier replaced by a spatial softmax (32 learned
keypoints, their expected image positions) and one linear layer to the feature size; one
encoder per camera (the policy builds a ModuleDict); random crops in training (84 -> 76 px),
centre crops at inference (`crop_images`). Written here because torchvision is not usable next
to the CPU torch build (FACTS.md). The layout is torchvision's resnet18: 7x7 stride-2 stem,
max-pool, four stages of two BasicBlocks.

`width` scales every stage's channels to width * (1, 2, 4, 8): 64 is ResNet-18 itself, the
recipe. `policy.rgb_width` defaults to 8 (1/64 of the convolutions' compute) because the full
width does not train in the CPU budget: docs/policy.md has the measured step times.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def _gn(c: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, c // 16), c)


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.norm1 = _gn(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.norm2 = _gn(c_out)
        self.down = None
        if stride != 1 or c_in != c_out:
            self.down = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), _gn(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.norm1(self.conv1(x)))
        y = self.norm2(self.conv2(y))
        return F.relu(y + (x if self.down is None else self.down(x)))


class SpatialSoftmax(nn.Module):
    """Feature map (B, C, H, W) -> expected (x, y) of `keypoints` learned heat maps (B, 2K)."""

    def __init__(self, channels: int, keypoints: int = 32) -> None:
        super().__init__()
        self.conv = nn.Conv2d(channels, keypoints, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.conv(x)
        B, K, H, W = h.shape
        attn = h.flatten(2).softmax(-1)  # (B, K, H*W)
        ys, xs = torch.meshgrid(
            torch.linspace(-1, 1, H, device=x.device), torch.linspace(-1, 1, W, device=x.device), indexing="ij"
        )
        grid = torch.stack([xs.flatten(), ys.flatten()], dim=-1)  # (H*W, 2)
        return (attn @ grid).flatten(1)


class RGBEncoder(nn.Module):
    """(B, 3, H, W) float in [0, 1] -> (B, out_dim)."""

    def __init__(self, out_dim: int = 64, width: int = 64, keypoints: int = 32) -> None:
        super().__init__()
        w = (width, 2 * width, 4 * width, 8 * width)
        self.stem = nn.Sequential(nn.Conv2d(3, w[0], 7, 2, 3, bias=False), _gn(w[0]), nn.ReLU(), nn.MaxPool2d(3, 2, 1))
        stages, c = [], w[0]
        for i, cw in enumerate(w):
            stages += [BasicBlock(c, cw, 1 if i == 0 else 2), BasicBlock(cw, cw, 1)]
            c = cw
        self.stages = nn.Sequential(*stages)
        self.pool = SpatialSoftmax(c, keypoints)
        self.head = nn.Linear(2 * keypoints, out_dim)  # robomimic's: keypoints -> features, linear
        self.out_dim = out_dim

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(self.pool(self.stages(self.stem(images))))


def crop_images(images: torch.Tensor, size: int, random: bool) -> torch.Tensor:
    """Crop (B, C, H, W) to size x size: one random offset per image in training, centred otherwise."""
    B, _, H, W = images.shape
    if size >= H and size >= W:
        return images
    if not random:
        top, left = (H - size) // 2, (W - size) // 2
        return images[:, :, top : top + size, left : left + size]
    tops = torch.randint(0, H - size + 1, (B,))
    lefts = torch.randint(0, W - size + 1, (B,))
    return torch.stack([images[i, :, t : t + size, l : l + size] for i, (t, l) in enumerate(zip(tops.tolist(), lefts.tolist()))])
