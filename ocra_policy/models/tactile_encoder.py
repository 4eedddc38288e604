"""Both tactile pads through one TactileViT, pooled features concatenated and projected.

The pooling of the ViT's tokens is ``policy.tactile_pooling``: their mean (the default), or a
4 x 4 grid of token means, which keeps where on the pad a pattern sits (the linear probe tells
hex from oct prisms at 0.91 with it against 0.74 with the mean, docs/tactile.md).

f_t = LayerNorm(W_p [ViT(left), ViT(right)]) + W_l [totals(left), totals(right)]: the ViT's
contact-pattern features plus each pad's total (normal, shear_x, shear_y) force, summed from
its force field. The ViT's LayerNorms make its features largely blind to load magnitude (a
50 g and a 300 g cup press the same shape), while the grip-force action and weight-dependent
goals hinge on exactly that magnitude; so the load gets its own projection instead of being
6 of ~400 inputs of one LayerNorm. The totals come out of `vit_features` in
newtons; the policy standardises them with the train split's statistics before `forward`
(its normaliser key `observation.tactile_totals`): a carried weight's shear of 0.6 vs 3 N is
then as large an input as the grip's 5-9 N normal force.

The ViT is the MAE-pretrained encoder of the tactile stage (`policy.tactile: pretrained`) or
the same architecture randomly initialised (`scratch`). Frozen by default
(`policy.tactile_finetune: false`): the pretrained prior is used as is, and training caches
its features once per frame instead of running 5 M parameters per sample. The pads share
the ViT (one sensor type); their order in the concatenation tells them apart.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from ocra_policy.models.tactile_vit import TactileViT, TactileViTConfig, pool_tokens, pooled_dim, tactile_input


def load_vit(kind: str, checkpoint: str | Path, seed: int = 0) -> TactileViT:
    """The pretrained encoder from `checkpoint`, or (scratch) its architecture with seeded random weights."""
    ckpt = Path(checkpoint)
    if kind == "pretrained":
        if not (ckpt / "config.json").is_file():
            raise FileNotFoundError(
                f"{ckpt}: no pretrained tactile encoder (config.json + model.safetensors); "
                "run `dvc repro tactile_pretrain` or set policy.tactile_encoder"
            )
        return TactileViT.from_pretrained(ckpt, encoder_only=True)
    if kind == "scratch":
        import json

        config = TactileViTConfig()
        if (ckpt / "config.json").is_file():  # same architecture as the pretrained one
            config = TactileViTConfig.from_dict(json.loads((ckpt / "config.json").read_text()))
        with torch.random.fork_rng():  # its own stream: the policy's init stays the same either way
            torch.manual_seed(10_000 + seed)
            return TactileViT(config)
    raise ValueError(f"unknown tactile encoder kind {kind!r}")


def summary_size(imprint: bool) -> int:
    """Values per pad beside the ViT's features: the 3 force totals, and the imprint's 2 spreads."""
    return 5 if imprint else 3


def pad_summary(force_fields: torch.Tensor, cell_mm: float, imprint: bool = False) -> torch.Tensor:
    """(B, pads, 3, h, w) newtons per cell -> (B, pads, 3 or 5): each pad's total (normal, shear_x,
    shear_y) in newtons, then with `imprint` the spread of its normal load over the field's rows
    (h) and over its columns (w): the load-weighted standard deviation of the cells' positions,
    in mm (about 0 without contact).

    The spread is the contact's extent, which the ViT's mean-pooled tokens mostly lose: Texture
    Sort's hexagonal and octagonal prisms press flats 17.3 and 12.4 mm wide, and the spread over
    the rows tells them apart where the mean of the tokens does not (docs/tactile.md)."""
    fields = force_fields.float()
    totals = fields.sum(dim=(-1, -2))
    if not imprint:
        return totals
    load = fields[:, :, 0].clamp(min=0.0)  # (B, pads, h, w); a negative reading presses nothing
    weights = load / (load.sum(dim=(-1, -2), keepdim=True) + 1e-6)
    over_rows, over_columns = _spread(weights.sum(dim=-1), cell_mm), _spread(weights.sum(dim=-2), cell_mm)
    return torch.cat([totals, torch.stack([over_rows, over_columns], dim=-1)], dim=-1)


def _spread(profile: torch.Tensor, cell_mm: float) -> torch.Tensor:
    """(..., n) weights summing to 1 (or 0) over n cells -> (...) their standard deviation, mm."""
    at = torch.arange(profile.shape[-1], dtype=profile.dtype) * cell_mm
    mean = (profile * at).sum(-1, keepdim=True)
    return ((profile * (at - mean) ** 2).sum(-1) + 1e-12).sqrt()


def prepare_force_fields(
    force_fields: torch.Tensor, cell_mm: float, vit_config: TactileViTConfig, imprint: bool = False
) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, pads, 3, h, w) newtons per cell -> the ViT's input (B, pads, 3, s, s) and each pad's
    summary (B, pads, 3 or 5): `pad_summary`. Any pad resolution: the field is resampled to the
    ViT's s x s grid here, so the networks (and the frozen encoder program) see one fixed shape."""
    B, pads = force_fields.shape[:2]
    c = vit_config
    x = tactile_input(force_fields.flatten(0, 1), kind=c.input_kind, cell_mm=cell_mm, size=c.image_size, scale=c.input_scale)
    return x.reshape(B, pads, *x.shape[1:]), pad_summary(force_fields, cell_mm, imprint)


class TactileEncoder(nn.Module):
    """Force fields (B, pads, 3, h, w) in newtons per cell -> features -> (B, out_dim).

    `vit_features` and `forward` are split so training can cache the frozen ViT's output.
    """

    def __init__(
        self,
        vit_config: TactileViTConfig,
        out_dim: int,
        n_pads: int = 2,
        cell_mm: float = 0.4,
        trainable: bool = False,
        pooling: str = "mean",
        dropout: float = 0.0,
        imprint: bool = False,
    ) -> None:
        super().__init__()
        if vit_config.input_kind != "force_field":
            raise ValueError(
                f"the tactile encoder was pretrained on '{vit_config.input_kind}' inputs; the policy "
                "feeds force fields (tactile_forces stage): pretrain with input_kind force_field"
            )
        self.vit = TactileViT(vit_config)
        # the MAE decoder is never used by the policy: drop it so it is neither saved nor loaded
        for name in ("decoder_embed", "decoder_blocks", "decoder_norm", "decoder_pred"):
            setattr(self.vit, name, nn.Identity())
        del self.vit.mask_token
        self.n_pads = n_pads
        self.cell_mm = cell_mm
        self.pooling = pooling  # of the ViT's tokens (tactile_vit.pool_tokens)
        self.vit_dim = pooled_dim(vit_config, pooling)
        self.trainable = trainable
        self.vit.requires_grad_(trainable)
        self.project = nn.Sequential(nn.Linear(n_pads * self.vit_dim, out_dim), nn.LayerNorm(out_dim))
        # on the pooled ViT features, in training only (no weights: checkpoints load as before)
        self.feature_dropout = nn.Dropout(dropout) if dropout > 0 else nn.Identity()
        self.imprint = imprint  # the pads' summaries hold their imprint's spread (pad_summary)
        self.summary_dim = summary_size(imprint)
        self.load_project = nn.Linear(n_pads * self.summary_dim, out_dim)
        self.out_dim = out_dim

    @property
    def feature_dim(self) -> int:
        """Size of the (cacheable) features of one frame: pooled ViT features + each pad's summary."""
        return self.n_pads * (self.vit_dim + self.summary_dim)

    def load_vit_weights(self, vit: TactileViT) -> None:
        state = {k: v for k, v in vit.state_dict().items() if not k.startswith(("decoder", "mask_token"))}
        self.vit.load_state_dict(state, strict=True)

    def train(self, mode: bool = True) -> TactileEncoder:
        super().train(mode)
        if not self.trainable:
            self.vit.eval()  # a frozen encoder always runs as at inference
        return self

    def vit_features(self, force_fields: torch.Tensor) -> torch.Tensor:
        """(B, pads, 3, h, w) -> (B, pads * (D + 3 or 5)): pooled ViT features, then pad summaries."""
        if force_fields.ndim != 5 or force_fields.shape[1] != self.n_pads:
            raise ValueError(f"expected (B, {self.n_pads}, 3, h, w) force fields, got {tuple(force_fields.shape)}")
        vit_input, summary = prepare_force_fields(force_fields, self.cell_mm, self.vit.config, self.imprint)
        with torch.set_grad_enabled(self.trainable and torch.is_grad_enabled()):
            return self.features(vit_input, summary)

    def features(self, vit_input: torch.Tensor, summary: torch.Tensor) -> torch.Tensor:
        """`prepare_force_fields` output (B, pads, 3, s, s) + (B, pads, 3 or 5) -> (B, pads * (D + 3 or 5))."""
        B = vit_input.shape[0]
        f = pool_tokens(self.vit.tokens(vit_input.flatten(0, 1)), self.pooling)
        return torch.cat([f.reshape(B, -1), summary.reshape(B, -1)], dim=-1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        """`vit_features` output, its pad summaries standardised -> (B, out_dim)."""
        n_load = self.summary_dim * self.n_pads
        return self.project(self.feature_dropout(features[..., :-n_load])) + self.load_project(features[..., -n_load:])
