"""params.yaml sections of the tactile stages (the sensor and corpus sections live in sim.tactile.config).

    tactile_flow:        {preset: medium, finest_scale: 1}
    tactile_forces:      {backend: unet, model_dir: models/tactile_force}
    tactile_force_model: {epochs: 10, field_samples: 16000, base_channels: 16}
    tactile_pretrain:    {images: 20000, batch_size: 64, depth: 12}
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pipeline.config import section


@section("tactile_flow")
@dataclass(frozen=True)
class TactileFlowParams:
    """OpenCV DIS from each pad's unloaded first frame to every frame."""

    preset: Literal["ultrafast", "fast", "medium"] = "medium"
    finest_scale: int = 1  # 1 = half resolution: same EPE as 0 on 240x320 particle images (0.088 vs
    # 0.082 px median on corpus pairs) in a third of the time (docs/tactile.md)
    patch_size: int | None = None  # None: the preset's
    patch_stride: int | None = None
    gradient_descent_iterations: int | None = None
    variational_refinement_iterations: int | None = None
    use_mean_normalization: bool = True  # robust to slow illumination drift
    warm_start: bool = True  # start each frame from the previous frame's flow (large motions)
    loaded_threshold_px: float = 0.25  # EPE metrics count pixels whose true motion exceeds this
    dtype: Literal["float16", "float32"] = "float32"

    def __post_init__(self) -> None:
        if not 0 <= self.finest_scale <= 6:
            raise ValueError(f"finest_scale: expected 0..6, got {self.finest_scale}")


@section("tactile_forces")
@dataclass(frozen=True)
class TactileForcesParams:
    """Flow -> 3-D force field per pad and frame, and per-pad totals."""

    backend: Literal["unet", "analytic"] = "unet"
    model_dir: str = "models/tactile_force"  # the unet's config.json + model.safetensors
    analytic_path: str = "models/tactile_force/analytic.json"  # the analytic baseline's coefficients
    batch_size: int = 16
    dtype: Literal["float16", "float32"] = "float16"  # force_field storage
    contact_threshold_n: float = 0.3  # frames whose true normal force is above count in the metrics
    # weight_separation: the per-episode statistic is the median of |shear_left| + |shear_right|
    # over frames where both pads press harder than hold_normal_n
    hold_normal_n: float = 1.0


@section("tactile_force_model")
@dataclass(frozen=True)
class TactileForceModelParams:
    """Training the U-Net on the corpus' rendered samples (their DIS flow -> true force field)."""

    seed: int = 0
    epochs: int = 10
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    base_channels: int = 16
    levels: int = 2
    coords: bool = True
    features: Literal["flow", "flow_divcurl", "physics"] = "physics"
    total_loss_weight: float = 1.0  # weight of the per-channel total-force loss next to the field loss
    field_samples: int = 16000  # field-stream samples (true flow + noise) added to the rendered ones
    flow_noise_px: float = 0.03  # Gaussian noise per cell on training flows (DIS error, pooled)
    threads: int = 2


@section("tactile_pretrain")
@dataclass(frozen=True)
class TactilePretrainParams:
    """MAE pretraining of the ViT tactile encoder on the corpus' force fields, then the probe."""

    seed: int = 0
    images: int = 24000  # training images seen (about 4-5 minutes on 2 cores at depth 12)
    batch_size: int = 64
    lr: float = 1.5e-3
    warmup_frac: float = 0.05
    weight_decay: float = 0.05
    mask_ratio: float = 0.75
    image_size: int = 64
    patch_size: int = 8
    embed_dim: int = 192
    depth: int = 12
    num_heads: int = 3
    decoder_dim: int = 128
    decoder_depth: int = 2
    norm_pix_loss: bool = False  # per-patch normalised MAE targets (see docs/tactile.md)
    noise_std: float = 0.02  # augmentation: additive noise on the scaled input
    checkpoint_every: int = 50  # steps
    probe_train: int = 4000  # corpus samples held out of pretraining for the probe
    probe_test: int = 2000
    threads: int = 2

    def __post_init__(self) -> None:
        if not 0 < self.mask_ratio < 1:
            raise ValueError("mask_ratio: expected 0 < value < 1")
        if (self.image_size // self.patch_size) ** 2 > 64:
            raise ValueError("image_size / patch_size must give <= 64 tokens (CPU budget)")
