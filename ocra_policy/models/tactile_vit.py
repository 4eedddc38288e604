"""ViT-tiny tactile encoder with a masked-autoencoder (MAE) decoder, and its input preprocessing.

Input: one pad's tactile reading as a (B, 3, 64, 64) tensor built by `tactile_input`:

- kind="force_field" (default; what the `tactile_forces` stage writes): a force field
  (3, h, w) in newtons per cell, channels (normal, shear_x, shear_y), cell size `cell_mm`
  (0.8 mm: 30x40 cells for a 240x320 pad at 0.1 mm/px; pass the artifact's attrs cell_mm).
  It becomes a traction density in kPa (independent of the cell size), is area-resampled to
  64x64 and divided by `scale` (default 20 kPa), so typical grasps give values of order 1.
- kind="flow": a displacement field (2, H, W) or (H, W, 2) in pixels (the `tactile_flow`
  stage's output) -> channels (u_x, u_y, divergence * 10), resampled, divided by `scale`
  (default 5 px).
- kind="frames": a particle image and its unloaded reference (uint8 (H, W)) ->
  channels (reference, current, 4 * (current - reference)) / 255, resampled.

64x64 at patch 8 gives 64 tokens: ViT-tiny (d=192, 12 layers, 3 heads, ~5.5 M parameters)
then runs at ~60-110 images/s of MAE training on 2 CPU cores (docs/tactile.md).

Encoder: patch embedding, fixed 2-D sin-cos position embedding, pre-norm transformer blocks,
final LayerNorm. `tokens(x)` -> (B, N, D); `forward(x)` -> (B, D) mean-pooled features.
MAE (He et al. 2022): `mae_loss(x)` masks `mask_ratio` (0.75) of the patches, encodes the
visible ones, decodes all with a light decoder and scores the per-patch normalised pixels of
the masked patches. Checkpoints are `config.json` + `model.safetensors` (no pickles).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
MODEL_TYPE = "ocra.tactile_vit/1"
InputKind = Literal["force_field", "flow", "frames"]
DEFAULT_SCALE = {"force_field": 20.0, "flow": 5.0, "frames": 1.0}


@dataclass(frozen=True)
class TactileViTConfig:
    image_size: int = 64
    patch_size: int = 8
    in_chans: int = 3
    embed_dim: int = 192
    depth: int = 12
    num_heads: int = 3
    mlp_ratio: float = 4.0
    decoder_dim: int = 128
    decoder_depth: int = 2
    decoder_heads: int = 4
    mask_ratio: float = 0.75
    norm_pix_loss: bool = False  # per-patch normalised targets (MAE's images); off for force fields
    norm_pix_eps: float = 1e-2  # variance floor of the normalisation (smooth patches are not noise)
    input_kind: InputKind = "force_field"  # what `tactile_input` should build for this encoder
    input_scale: float = 20.0  # `scale` passed to tactile_input (kPa for force fields)

    def __post_init__(self) -> None:
        if self.image_size % self.patch_size:
            raise ValueError(f"image_size {self.image_size} is not a multiple of patch_size {self.patch_size}")
        if self.embed_dim % self.num_heads or self.decoder_dim % self.decoder_heads:
            raise ValueError("embed_dim / decoder_dim must be divisible by their head counts")

    @property
    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2

    def to_dict(self) -> dict:
        return {"model_type": MODEL_TYPE, **dataclasses.asdict(self)}

    @classmethod
    def from_dict(cls, d: dict) -> TactileViTConfig:
        d = {k: v for k, v in d.items() if k != "model_type"}
        unknown = set(d) - {f.name for f in dataclasses.fields(cls)}
        if unknown:
            raise ValueError(f"unknown TactileViTConfig field(s): {sorted(unknown)}")
        return cls(**d)


# ----------------------------------------------------------------------------- preprocessing


def _as_tensor(a) -> torch.Tensor:
    if isinstance(a, torch.Tensor):
        return a.detach().float()
    return torch.from_numpy(np.ascontiguousarray(np.asarray(a, dtype=np.float32)))


def _resample(x: torch.Tensor, size: int) -> torch.Tensor:
    if x.shape[-2:] == (size, size):
        return x
    # area averaging when shrinking (keeps totals' proportions), bilinear when growing
    if x.shape[-2] >= size and x.shape[-1] >= size:
        return F.adaptive_avg_pool2d(x, (size, size))
    return F.interpolate(x, size=(size, size), mode="bilinear", align_corners=False)


def tactile_input(
    data,
    *,
    kind: InputKind = "force_field",
    reference=None,
    cell_mm: float = 0.8,
    size: int = 64,
    scale: float | None = None,
) -> torch.Tensor:
    """One pad's reading (or a batch) -> (B, 3, size, size) float32 encoder input (see module doc).

    force_field: (3, h, w) or (B, 3, h, w) newtons per cell, channels (normal, shear_x, shear_y).
    flow: (2, H, W), (H, W, 2) or batched, pixels. frames: uint8 (H, W) or (B, H, W) + reference.
    """
    scale = DEFAULT_SCALE[kind] if scale is None else float(scale)
    x = _as_tensor(data)
    if kind == "force_field":
        if x.ndim == 3:
            x = x[None]
        if x.ndim != 4 or x.shape[1] != 3:
            raise ValueError(f"force_field must be (3,h,w) or (B,3,h,w), got {tuple(x.shape)}")
        x = x * (1000.0 / (cell_mm * cell_mm))  # N per cell -> N/mm^2 * 1000 = kPa
        x = _resample(x, size)
    elif kind == "flow":
        if x.ndim == 3:
            x = x[None]
        if x.ndim != 4:
            raise ValueError(f"flow must be (2,H,W), (H,W,2) or batched, got {tuple(x.shape)}")
        if x.shape[1] != 2 and x.shape[-1] == 2:
            x = x.permute(0, 3, 1, 2)
        ux, uy = x[:, 0], x[:, 1]
        div = torch.zeros_like(ux)
        div[:, :, 1:-1] += (ux[:, :, 2:] - ux[:, :, :-2]) / 2
        div[:, 1:-1, :] += (uy[:, 2:, :] - uy[:, :-2, :]) / 2
        x = _resample(torch.stack([ux, uy, 10.0 * div], dim=1), size)
    elif kind == "frames":
        if reference is None:
            raise ValueError("kind='frames' needs the unloaded reference frame")
        ref = _as_tensor(reference)
        if x.ndim == 2:
            x = x[None]
        if ref.ndim == 2:
            ref = ref[None].expand_as(x)
        x = torch.stack([ref, x, 4.0 * (x - ref)], dim=1) / 255.0
        x = _resample(x, size)
    else:
        raise ValueError(f"unknown tactile input kind {kind!r}; use force_field, flow or frames")
    return (x / scale).contiguous()


# ----------------------------------------------------------------------------- model


def sincos_pos_embed(dim: int, grid: int) -> torch.Tensor:
    """Fixed 2-D sine-cosine position embedding (grid*grid, dim), as in MAE."""
    assert dim % 4 == 0
    omega = 1.0 / 10000 ** (torch.arange(dim // 4, dtype=torch.float64) / (dim / 4))
    ys, xs = torch.meshgrid(torch.arange(grid, dtype=torch.float64), torch.arange(grid, dtype=torch.float64), indexing="ij")
    out = []
    for pos in (ys.flatten(), xs.flatten()):
        ang = pos[:, None] * omega[None]
        out += [torch.sin(ang), torch.cos(ang)]
    return torch.cat(out, dim=1).float()


class Block(nn.Module):
    """Pre-norm transformer block (multi-head self-attention + GELU MLP)."""

    def __init__(self, dim: int, heads: int, mlp_ratio: float) -> None:
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(dim, eps=1e-6)
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)
        self.norm2 = nn.LayerNorm(dim, eps=1e-6)
        hidden = int(dim * mlp_ratio)
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, N, D = x.shape
        qkv = self.qkv(self.norm1(x)).reshape(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)
        a = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])
        x = x + self.proj(a.transpose(1, 2).reshape(B, N, D))
        return x + self.mlp(self.norm2(x))


class TactileViT(nn.Module):
    """ViT tactile encoder (+ MAE decoder). forward(x) -> (B, D); tokens(x) -> (B, N, D)."""

    def __init__(self, config: TactileViTConfig | None = None) -> None:
        super().__init__()
        self.config = c = config or TactileViTConfig()
        g = c.image_size // c.patch_size
        self.patch_embed = nn.Conv2d(c.in_chans, c.embed_dim, c.patch_size, c.patch_size)
        self.register_buffer("pos_embed", sincos_pos_embed(c.embed_dim, g)[None], persistent=False)
        self.blocks = nn.ModuleList(Block(c.embed_dim, c.num_heads, c.mlp_ratio) for _ in range(c.depth))
        self.norm = nn.LayerNorm(c.embed_dim, eps=1e-6)
        # MAE decoder
        self.decoder_embed = nn.Linear(c.embed_dim, c.decoder_dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, c.decoder_dim))
        self.register_buffer("decoder_pos_embed", sincos_pos_embed(c.decoder_dim, g)[None], persistent=False)
        self.decoder_blocks = nn.ModuleList(
            Block(c.decoder_dim, c.decoder_heads, c.mlp_ratio) for _ in range(c.decoder_depth)
        )
        self.decoder_norm = nn.LayerNorm(c.decoder_dim, eps=1e-6)
        self.decoder_pred = nn.Linear(c.decoder_dim, c.patch_size**2 * c.in_chans)
        self._init_weights()

    @property
    def feature_dim(self) -> int:
        return self.config.embed_dim

    def _init_weights(self) -> None:
        w = self.patch_embed.weight.data
        nn.init.xavier_uniform_(w.view(w.shape[0], -1))
        nn.init.normal_(self.mask_token, std=0.02)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
            elif isinstance(m, nn.LayerNorm):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def _check(self, x: torch.Tensor) -> None:
        c = self.config
        if x.ndim != 4 or x.shape[1:] != (c.in_chans, c.image_size, c.image_size):
            raise ValueError(
                f"TactileViT expects (B, {c.in_chans}, {c.image_size}, {c.image_size}) from tactile_input, "
                f"got {tuple(x.shape)}"
            )

    def embed(self, x: torch.Tensor) -> torch.Tensor:
        self._check(x)
        return self.patch_embed(x).flatten(2).transpose(1, 2) + self.pos_embed

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, N, D) normalised patch tokens (N = (H/patch)^2)."""
        t = self.embed(x)
        for blk in self.blocks:
            t = blk(t)
        return self.norm(t)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, C, H, W) -> (B, D) mean-pooled features."""
        return self.tokens(x).mean(dim=1)

    # --------------------------------------------------------------------- MAE

    def patchify(self, x: torch.Tensor) -> torch.Tensor:
        p, B, C = self.config.patch_size, x.shape[0], x.shape[1]
        g = x.shape[-1] // p
        x = x.reshape(B, C, g, p, g, p).permute(0, 2, 4, 3, 5, 1)
        return x.reshape(B, g * g, p * p * C)

    def mae_loss(
        self,
        x: torch.Tensor,
        mask_ratio: float | None = None,
        generator: torch.Generator | None = None,
        target: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Masked-autoencoding loss; returns (loss, predicted patches (B,N,p*p*C), mask (B,N) 1=masked).

        target: what to reconstruct (default x); pass the clean input when x carries augmentation
        noise, so per-patch normalisation does not turn empty patches into unit-variance noise.
        """
        ratio = self.config.mask_ratio if mask_ratio is None else mask_ratio
        t = self.embed(x)
        B, N, D = t.shape
        keep = max(1, int(round(N * (1 - ratio))))
        noise = torch.rand(B, N, generator=generator, device=x.device)
        ids_shuffle = noise.argsort(dim=1)
        ids_restore = ids_shuffle.argsort(dim=1)
        ids_keep = ids_shuffle[:, :keep]
        t = torch.gather(t, 1, ids_keep[..., None].expand(-1, -1, D))
        for blk in self.blocks:
            t = blk(t)
        t = self.decoder_embed(self.norm(t))
        mask_tokens = self.mask_token.expand(B, N - keep, -1)
        t = torch.cat([t, mask_tokens], dim=1)
        t = torch.gather(t, 1, ids_restore[..., None].expand(-1, -1, t.shape[-1])) + self.decoder_pos_embed
        for blk in self.decoder_blocks:
            t = blk(t)
        pred = self.decoder_pred(self.decoder_norm(t))
        target = self.patchify(x if target is None else target)
        if self.config.norm_pix_loss:
            mean, var = target.mean(-1, keepdim=True), target.var(-1, keepdim=True)
            target = (target - mean) / (var + self.config.norm_pix_eps).sqrt()
        mask = torch.ones(B, N, device=x.device)
        mask[:, :keep] = 0
        mask = torch.gather(mask, 1, ids_restore)
        loss = (((pred - target) ** 2).mean(-1) * mask).sum() / mask.sum()
        return loss, pred, mask

    # --------------------------------------------------------------------- checkpoints

    def save_pretrained(self, directory: str | Path) -> Path:
        """Write config.json + model.safetensors into `directory` (created if needed)."""
        from safetensors.torch import save_file

        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        (d / CONFIG_NAME).write_text(json.dumps(self.config.to_dict(), indent=2) + "\n")
        state = {k: v.detach().contiguous().cpu() for k, v in self.state_dict().items()}
        save_file(state, str(d / WEIGHTS_NAME), metadata={"model_type": MODEL_TYPE})
        return d

    @classmethod
    def from_pretrained(cls, directory: str | Path, encoder_only: bool = False) -> TactileViT:
        """Load a checkpoint written by save_pretrained (strict: every tensor must match)."""
        from safetensors.torch import load_file

        d = Path(directory)
        cfg_path, w_path = d / CONFIG_NAME, d / WEIGHTS_NAME
        if not cfg_path.is_file() or not w_path.is_file():
            raise FileNotFoundError(
                f"{d}: expected {CONFIG_NAME} + {WEIGHTS_NAME} (run `dvc repro tactile_pretrain`)"
            )
        model = cls(TactileViTConfig.from_dict(json.loads(cfg_path.read_text())))
        state = load_file(str(w_path))
        if encoder_only:
            state = {k: v for k, v in state.items() if not k.startswith(("decoder", "mask_token"))}
        missing, unexpected = model.load_state_dict(state, strict=not encoder_only)
        if unexpected or (missing and not encoder_only):
            raise ValueError(f"{w_path}: unexpected {unexpected}, missing {missing}")
        return model

    def num_parameters(self, encoder_only: bool = True) -> int:
        return sum(
            p.numel()
            for n, p in self.named_parameters()
            if not (encoder_only and n.startswith(("decoder", "mask_token")))
        )


TOKEN_POOLINGS = ("mean", "grid4")


def pool_tokens(tokens: torch.Tensor, pooling: str) -> torch.Tensor:
    """(B, N, D) patch tokens -> features: `mean` (B, D), TactileViT.forward's; `grid4` (B, 16 D),
    the square token grid average-pooled to 4 x 4 cells, so a feature keeps where on the pad it
    sits (the mean is a bag of local patterns and hardly sees a contact band's width:
    docs/tactile.md, "Pooling is most of the gap")."""
    if pooling == "mean":
        return tokens.mean(dim=1)
    if pooling == "grid4":
        B, N, D = tokens.shape
        g = math.isqrt(N)
        if g * g != N or g < 4:
            raise ValueError(f"grid4 pooling needs a square token grid of side >= 4, got {N} tokens")
        grid = tokens.transpose(1, 2).reshape(B, D, g, g)
        return F.adaptive_avg_pool2d(grid, 4).flatten(1)
    raise ValueError(f"unknown token pooling {pooling!r}; known: {TOKEN_POOLINGS}")


def pooled_dim(config: TactileViTConfig, pooling: str) -> int:
    """Size of pool_tokens' features for a ViT of `config`."""
    if pooling not in TOKEN_POOLINGS:
        raise ValueError(f"unknown token pooling {pooling!r}; known: {TOKEN_POOLINGS}")
    return config.embed_dim * (16 if pooling == "grid4" else 1)


def frozen_features(model: TactileViT, x: torch.Tensor, batch: int = 256) -> torch.Tensor:
    """Pooled features of a large input tensor in eval mode without gradients (for probes)."""
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, x.shape[0], batch):
            out.append(model(x[i : i + batch]))
    return torch.cat(out) if out else torch.zeros(0, model.feature_dim)


__all__ = ["TactileViT", "TactileViTConfig", "tactile_input", "frozen_features", "sincos_pos_embed", "pool_tokens",
           "pooled_dim", "TOKEN_POOLINGS"]
