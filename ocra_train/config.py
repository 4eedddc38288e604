"""params.yaml sections of the learning half: `dataset`, `policy`, `train`, `export`.

`policy` describes the main model (the paper's Ours by default). Each name in `train.variants`
is that section plus the fixed overrides in `VARIANTS`, so the baselines and ablations differ
from Ours in exactly the fields the paper changes and share every other hyperparameter.
`dvc exp run -S policy.obs=scene_cloud` changes the main model ("ours") itself.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import ParamsError, section

ObsKind = Literal["object_cloud", "scene_cloud", "rgb"]
TactileKind = Literal["pretrained", "scratch", "none"]
FusionKind = Literal["resfilm", "concat"]

# Variant name -> overrides of the `policy` section (names as in the paper's tables).
VARIANTS: dict[str, dict[str, str]] = {
    "ours": {},
    "dp_rgb": {"obs": "rgb", "tactile": "none"},  # DP (RGB)
    "dp_wo_oc": {"obs": "scene_cloud", "tactile": "none"},  # DP (w/o OC): whole scene cloud
    "ours_wo_tactile": {"tactile": "none"},
    "ours_wo_pretrain": {"tactile": "scratch"},  # same ViT, random init
    "ours_wo_fusion": {"fusion": "concat"},  # concatenation instead of ResFiLM
}
# How the paper's tables name them.
VARIANT_TITLES: dict[str, str] = {
    "ours": "Ours", "dp_rgb": "DP (RGB)", "dp_wo_oc": "DP (w/o OC)", "ours_wo_tactile": "Ours w/o tactile",
    "ours_wo_pretrain": "Ours w/o pretrain", "ours_wo_fusion": "Ours w/o fusion",
}


@section("dataset")
@dataclass(frozen=True)
class DatasetParams:
    action: Literal["relative", "absolute"] = "relative"  # per-step object motion, or target pose
    val_fraction: float = 0.2  # held-out episodes (at least one when a task has >= 2)
    split_seed: int = 0
    image_size: int = 84  # RGB frames are area-resized to image_size x image_size
    n_points: int = 512  # object-cloud points kept per frame (random subset, fixed seed)
    n_scene_points: int = 512  # scene-cloud points kept per frame
    # Cleaning of the perceived object trajectory before it becomes states and actions
    # (pipeline/registration/smooth.py): steps beyond these limits, or failed by registration's
    # quality gate, are bridged from their neighbours; the translation is anchored to the
    # object cloud's centroid over `anchor_window` frames (0 = off); the motion is smoothed over
    # `smooth_steps` (odd; 1 = off).
    max_step_rotation_deg: float = 10.0  # 200 deg/s at 20 fps
    max_step_translation_m: float = 0.06
    anchor_window: int = 9
    smooth_steps: int = 5
    def __post_init__(self) -> None:
        if self.smooth_steps < 1 or self.smooth_steps % 2 == 0:
            raise ValueError(f"smooth_steps must be odd and >= 1, got {self.smooth_steps}")
        if self.anchor_window < 0:
            raise ValueError(f"anchor_window must be >= 0 frames (0 = off), got {self.anchor_window}")
        if self.max_step_rotation_deg <= 0 or self.max_step_translation_m <= 0:
            raise ValueError("max_step_rotation_deg and max_step_translation_m must be > 0")
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if min(self.image_size, self.n_points, self.n_scene_points) <= 0:
            raise ValueError("image_size, n_points and n_scene_points must be positive")


@section("policy")
@dataclass(frozen=True)
class PolicyParams:
    obs: ObsKind = "object_cloud"
    tactile: TactileKind = "pretrained"
    fusion: FusionKind = "resfilm"
    resfilm_alpha: Literal["scalar", "per_channel"] = "scalar"  # one gate, or one per feature channel
    tactile_encoder: str = "models/tactile_encoder"  # pretrained TactileViT (config.json + safetensors)
    tactile_finetune: bool = False  # False: the ViT stays frozen (features cached once in training)
    # the latest observation steps whose touch is encoded: 1 halves the ViT's share of a chunk
    # (touch is a present-state signal; motion history comes from the clouds and poses)
    tactile_obs_steps: int = 1
    use_state: bool = True  # the object's current pose (translation + 6D rotation) as input
    n_obs_steps: int = 2
    horizon: int = 16
    # actions executed per chunk; per task name, "default" for the others
    n_action_steps: dict[str, int] = field(default_factory=lambda: {"default": 8, "weight_sort": 4})
    n_points: int = 128  # points the cloud encoder sees per frame (random subset of the dataset's);
    # the per-point MLP dominates training cost on CPU: 256 points cost ~1.5x per step
    feature_dim: int = 64  # per-modality feature size (cloud, tactile, RGB per camera, state)
    # ResNet-18 stage widths are rgb_width * (1, 2, 4, 8); 64 is the recipe's (torchvision's), too
    # slow to train on 2 cores (docs/policy.md: ~59 s a step against 1.2 s at 8)
    rgb_width: int = 8
    rgb_crop: int = 76  # random crop in training, centre crop at inference (Diffusion Policy)
    # Diffusion Policy uses (256, 512, 1024) on GPUs; (32, 64, 128) keeps 10 DDIM steps + the tactile
    # ViT under 50 ms on 2 cores and a variant's training within minutes
    unet_dims: tuple[int, ...] = (32, 64, 128)
    unet_kernel_size: int = 5
    unet_groups: int = 8
    step_embed_dim: int = 64  # diffusion-step embedding
    num_train_timesteps: int = 100
    num_inference_steps: int = 10
    beta_schedule: str = "squaredcos_cap_v2"
    # sample: the denoiser regresses the clean chunk. On the default Stack demos after 1000 steps
    # it learned the observation -> action mapping and epsilon did not (docs/policy.md)
    prediction_type: Literal["epsilon", "sample"] = "sample"
    clip_sample: bool = True

    def __post_init__(self) -> None:
        if self.n_obs_steps < 1 or self.horizon < 1:
            raise ValueError("n_obs_steps and horizon must be positive")
        if not 1 <= self.tactile_obs_steps <= self.n_obs_steps:
            raise ValueError(f"tactile_obs_steps must be in 1..n_obs_steps, got {self.tactile_obs_steps}")
        if "default" not in self.n_action_steps:
            raise ValueError("n_action_steps needs a 'default' entry")
        for task, n in self.n_action_steps.items():
            if not 1 <= n <= self.horizon - self.n_obs_steps + 1:
                raise ValueError(
                    f"n_action_steps.{task}={n}: need 1 <= n <= horizon - n_obs_steps + 1 "
                    f"= {self.horizon - self.n_obs_steps + 1}"
                )
        down = 2 ** (len(self.unet_dims) - 1)
        if self.horizon % down:
            raise ValueError(f"horizon {self.horizon} must be a multiple of {down} (U-Net downsamplings)")
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError("num_inference_steps cannot exceed num_train_timesteps")

    def action_steps_for(self, task: str) -> int:
        return self.n_action_steps.get(task, self.n_action_steps["default"])


@section("train")
@dataclass(frozen=True)
class TrainParams:
    seed: int = 0
    steps: int = 1000  # optimiser steps per variant (sized for a few minutes on 2 cores)
    batch_size: int = 64
    lr: float = 1e-3  # short CPU runs: 3e-4 (Diffusion Policy's 1e-4 regime) underfits in 1000 steps
    alpha_lr_scale: float = 10.0  # learning-rate multiplier of ResFiLM's alpha
    weight_decay: float = 1e-6
    warmup_steps: int = 100  # linear warm-up, then cosine decay to 0
    ema_power: float = 0.75  # Diffusion Policy's EMA warm-up: decay = 1 - (1 + step)^-power
    ema_max_decay: float = 0.9999
    checkpoint_every: int = 250  # steps between resumable checkpoints
    log_every: int = 25  # steps between loss-curve points
    val_every: int = 250  # steps between validation losses
    eval_stride: int = 2  # offline evaluation predicts at every eval_stride-th held-out frame
    threads: int = 0  # torch threads per variant; 0 = the cores divided among the workers
    # variants trained at once, one process each; null = one per core (OCRA_WORKERS overrides).
    # Small networks use one core each far better than two cores together.
    workers: int | None = None
    # fraction of training windows reflected through the world's x = 0 plane, per task name
    # ("default" for the others); 0 = off. Only for x-symmetric tasks (ocra_train.augment);
    # every variant alike (images flipped with the cameras swapped, the pads swapped)
    mirror_x: dict[str, float] = field(default_factory=lambda: {"default": 0.0})
    # variants to train, per task name ("default" for the others); names from VARIANTS
    variants: dict[str, list[str]] = field(
        default_factory=lambda: {
            "default": ["ours"],
            "stack": ["ours", "dp_rgb", "dp_wo_oc"],
            "weight_sort": ["ours", "ours_wo_tactile"],
        }
    )

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch_size < 1 or self.lr <= 0:
            raise ValueError("steps, batch_size and lr must be positive")
        if "default" not in self.variants:
            raise ValueError("variants needs a 'default' entry")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers: must be >= 1 or null, got {self.workers}")
        if "default" not in self.mirror_x:
            raise ValueError("mirror_x needs a 'default' entry")
        for task, frac in self.mirror_x.items():
            if not 0.0 <= frac <= 1.0:
                raise ValueError(f"mirror_x.{task}: a fraction of windows in [0, 1], got {frac}")
        for task, names in self.variants.items():
            unknown = [n for n in names if n not in VARIANTS]
            if unknown:
                raise ValueError(f"variants.{task}: unknown {unknown}; known: {', '.join(VARIANTS)}")

    def variants_for(self, task: str) -> list[str]:
        return list(self.variants.get(task, self.variants["default"]))

    def mirror_for(self, task: str) -> float:
        return float(self.mirror_x.get(task, self.mirror_x["default"]))


@section("export")
@dataclass(frozen=True)
class ExportParams:
    use_ema: bool = True  # export the EMA weights (what evaluation used)


def variant_policy(policy: PolicyParams, name: str) -> PolicyParams:
    """The `policy` section with variant `name`'s overrides applied."""
    if name not in VARIANTS:
        raise ParamsError(f"unknown policy variant '{name}'; known: {', '.join(VARIANTS)}")
    return dataclasses.replace(policy, **VARIANTS[name])
