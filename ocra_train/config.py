"""params.yaml sections of the training side: `dataset`, `train`, `export`.

The `policy` section (the main model, the paper's Ours by default, and the variants as its
overrides) is ocra_policy.config's: the same dataclass is every export's config.json.
`dvc exp run -S policy.obs=scene_cloud` changes the main model ("ours") itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section
from ocra_policy.config import VARIANTS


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


@section("train")
@dataclass(frozen=True)
class TrainParams:
    seed: int = 0
    # optimiser steps per variant (sized for a few minutes on 2 cores): one number for every task,
    # or per task name ("default" for the others), like mirror_x
    steps: int | dict[str, int] = 1000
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
    # data-parallel processes per variant (ocra_train.distributed: torchrun, DDP over gloo); the
    # total batch stays batch_size. 1 = one process (the default); a run launched by torchrun
    # takes torchrun's WORLD_SIZE instead
    nproc: int = 1
    # fraction of training windows reflected through the world's x = 0 plane: one fraction, or
    # one per task name ("default" for the others); 0 = off. Only for x-symmetric tasks
    # (ocra_train.augment); every variant alike (images flipped with the cameras swapped, the pads swapped)
    mirror_x: float | dict[str, float] = field(default_factory=lambda: {"default": 0.0})
    # keyframe-focused sampling (ocra_train.keyframes): the train windows whose demonstrated
    # motion the observed velocity predicts worst, those above keyframe_quantile, are drawn
    # 1 + keyframe_repeat times an epoch; one count, or one per task name; 0 = off
    keyframe_repeat: int | dict[str, int] = field(default_factory=lambda: {"default": 0})
    keyframe_quantile: float = 0.9
    # variants to train, per task name ("default" for the others); names from VARIANTS
    variants: dict[str, list[str]] = field(
        default_factory=lambda: {
            "default": ["ours"],
            "stack": ["ours", "dp_rgb", "dp_wo_oc"],
            "weight_sort": ["ours", "ours_wo_tactile"],
        }
    )

    def __post_init__(self) -> None:
        for where, n in _each_task(self.steps, "steps"):
            if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                raise ValueError(f"{where}: a positive whole number of optimiser steps, got {n!r}")
        if self.batch_size < 1 or self.lr <= 0:
            raise ValueError(f"batch_size and lr must be positive; got {self.batch_size} and {self.lr}")
        if "default" not in self.variants:
            raise ValueError("variants needs a 'default' entry")
        if self.nproc < 1:
            raise ValueError(f"nproc: data-parallel processes, must be >= 1, got {self.nproc}")
        if self.batch_size % self.nproc:
            raise ValueError(f"batch_size: {self.batch_size} must split evenly over nproc = {self.nproc} processes")
        if self.workers is not None and self.workers < 1:
            raise ValueError(f"workers: must be >= 1 or null, got {self.workers}")
        for where, frac in _each_task(self.mirror_x, "mirror_x"):
            if isinstance(frac, bool) or not isinstance(frac, (int, float)) or not 0.0 <= frac <= 1.0:
                raise ValueError(f"{where}: a fraction of windows in [0, 1], got {frac!r}")
        for where, n in _each_task(self.keyframe_repeat, "keyframe_repeat"):
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ValueError(f"{where}: extra draws of a keyframe window an epoch, a whole number >= 0, got {n!r}")
        if not 0.0 < self.keyframe_quantile < 1.0:
            raise ValueError(f"keyframe_quantile: a quantile of the windows' surprise, in (0, 1); got {self.keyframe_quantile!r}")
        for task, names in self.variants.items():
            unknown = [n for n in names if n not in VARIANTS]
            if unknown:
                raise ValueError(f"variants.{task}: unknown {unknown}; known: {', '.join(VARIANTS)}")

    def variants_for(self, task: str) -> list[str]:
        return list(self.variants.get(task, self.variants["default"]))

    def steps_for(self, task: str) -> int:
        return int(_for_task(self.steps, task))

    def mirror_for(self, task: str) -> float:
        return float(_for_task(self.mirror_x, task))

    def keyframe_repeat_for(self, task: str) -> int:
        return int(_for_task(self.keyframe_repeat, task))


def _each_task(value, key: str) -> list[tuple[str, object]]:
    """(where, value) of a param that is one value for every task or one per task name; a
    per-task mapping needs a 'default' entry."""
    if not isinstance(value, dict):
        return [(key, value)]
    if "default" not in value:
        raise ValueError(f"{key}: per task name needs a 'default' entry")
    return [(f"{key}.{task}", v) for task, v in value.items()]


def _for_task(value, task: str):
    return value.get(task, value["default"]) if isinstance(value, dict) else value


@section("export")
@dataclass(frozen=True)
class ExportParams:
    use_ema: bool = True  # export the EMA weights (what evaluation used)
