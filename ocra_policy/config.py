"""The policy's one configuration: params.yaml's `policy` section and every export's config.json.

`PolicyConfig` declares every field once, in config.json's order. Most are the model's knobs,
set in params.yaml; the fields marked `set_by_training` come from the task, the variant and the
dataset (cameras, image size, pads, the pretrained ViT's config) and are written to config.json
only. `PolicyParams`, the params.yaml section, is the same dataclass with the two choices that
are per run rather than per checkpoint: `n_action_steps` per task name and the pretrained
encoder's folder; `checkpoint_config` turns it into the PolicyConfig a run saves. Each name in
`train.variants` is the section plus the fixed overrides in `VARIANTS`, so the baselines and
ablations differ from Ours in exactly the fields the paper changes.

The configuration/modeling split follows LeRobot: this file has no torch code, so a reader
(or deploy) can inspect a checkpoint's horizons, inputs and action layout without the model;
`input_features` / `output_features` declare the observation and action keys with their shapes.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from pipeline.actions import ACTION_DIM, STATE_DIM
from pipeline.config import ParamsError, section
from ocra_policy.observation import ACTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key

POLICY_SCHEMA = "ocra.policy/1"
CONFIG_NAME = "config.json"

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


def set_by_training(default: Any = dataclasses.MISSING, factory: Any = dataclasses.MISSING):
    """A field a training run fills in from the task, variant or dataset: config.json only."""
    return field(default=default, default_factory=factory, metadata={"set_by_training": True})


@dataclass(frozen=True)
class PolicyConfig:
    variant: str = set_by_training("ours")
    task: str = set_by_training("")
    obs: ObsKind = "object_cloud"
    tactile: TactileKind = "pretrained"
    fusion: FusionKind = "resfilm"
    resfilm_alpha: Literal["scalar", "per_channel"] = "scalar"  # one gate, or one per feature channel
    tactile_finetune: bool = False  # False: the ViT stays frozen (features cached once in training)
    # the latest observation steps whose touch is encoded: 1 halves the ViT's share of a chunk
    # (touch is a present-state signal; motion history comes from the clouds and poses)
    tactile_obs_steps: int = 1
    # how the ViT's patch tokens become a pad's features: mean, or grid4 (a 4 x 4 grid of token
    # means, 16x the size; keeps where on the pad a contact pattern sits)
    tactile_pooling: Literal["mean", "grid4"] = "mean"
    tactile_dropout: float = 0.0  # on the pooled ViT features, in training only
    # each pad's imprint spread (over the force field's rows and columns, mm) beside its force
    # totals (models.tactile_encoder.pad_summary); params.yaml: per task name
    tactile_imprint: bool = False
    use_state: bool = True  # the object's current pose (translation + 6D rotation) as input
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8  # actions executed per chunk (params.yaml: per task name)
    action_mode: Literal["relative", "absolute"] = set_by_training("relative")  # see pipeline.actions
    action_dim: int = set_by_training(ACTION_DIM)
    state_dim: int = set_by_training(STATE_DIM)
    n_points: int = 128  # points the cloud encoder sees per frame (random subset of the dataset's);
    # the per-point MLP dominates training cost on CPU: 256 points cost ~1.5x per step
    feature_dim: int = 64  # per-modality feature size (cloud, tactile, RGB per camera, state)
    cameras: tuple[str, ...] = set_by_training(("cam0", "cam1"))
    image_size: int = set_by_training(84)
    # ResNet-18 stage widths are rgb_width * (1, 2, 4, 8); 64 is the recipe's (torchvision's), too
    # slow to train on 2 cores (docs/policy.md: ~59 s a step against 1.2 s at 8)
    rgb_width: int = 8
    rgb_crop: int = 76  # random crop in training, centre crop at inference (Diffusion Policy)
    n_pads: int = set_by_training(2)
    tactile_cell_mm: float = set_by_training(0.4)
    tactile_vit: dict[str, Any] = set_by_training(factory=dict)  # TactileViTConfig.to_dict()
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
        for name, allowed in (
            ("obs", ("object_cloud", "scene_cloud", "rgb")),
            ("tactile", ("pretrained", "scratch", "none")),
            ("fusion", ("resfilm", "concat")),
            ("action_mode", ("relative", "absolute")),
            ("prediction_type", ("epsilon", "sample")),
            ("tactile_pooling", ("mean", "grid4")),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"PolicyConfig.{name}={getattr(self, name)!r}; expected one of {allowed}")
        if not 1 <= self.tactile_obs_steps <= self.n_obs_steps:
            raise ValueError("tactile_obs_steps must be between 1 and n_obs_steps")
        if not 0.0 <= self.tactile_dropout < 1.0:
            raise ValueError(f"PolicyConfig.tactile_dropout={self.tactile_dropout!r}; expected 0 <= p < 1")
        if self.n_obs_steps - 1 + self.n_action_steps > self.horizon:
            raise ValueError("n_obs_steps - 1 + n_action_steps must fit in horizon")

    @property
    def uses_tactile(self) -> bool:
        return self.tactile != "none"

    @property
    def input_keys(self) -> list[str]:
        """Observation keys predict() needs for this variant."""
        keys = {"object_cloud": [POINT_CLOUD], "scene_cloud": [SCENE_CLOUD]}.get(self.obs)
        keys = list(keys) if keys else [image_key(c) for c in self.cameras]
        if self.uses_tactile:
            keys.append(TACTILE)
        if self.use_state:
            keys.append(STATE)
        return keys

    @property
    def input_features(self) -> dict[str, tuple]:
        """Observation key -> shape of one step (None: any number of points), as predict() takes them."""
        shapes: dict[str, tuple] = {POINT_CLOUD: (None, 4), SCENE_CLOUD: (None, 3), STATE: (self.state_dim,)}
        shapes.update({image_key(c): (self.image_size, self.image_size, 3) for c in self.cameras})
        return {k: shapes.get(k, (self.n_pads, 3, None, None)) for k in self.input_keys}

    @property
    def output_features(self) -> dict[str, tuple]:
        """Action key -> shape of one chunk."""
        return {ACTION: (self.horizon, self.action_dim)}

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["cameras"], d["unet_dims"] = list(self.cameras), list(self.unet_dims)
        if not self.tactile_imprint:  # written only when on: a policy without it keeps its bytes and run hash
            del d["tactile_imprint"]
        return {"schema": POLICY_SCHEMA, **d}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        d = dict(d)
        schema = d.pop("schema", None)
        if schema != POLICY_SCHEMA:
            raise ValueError(f"policy config schema is {schema!r}, expected {POLICY_SCHEMA!r}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown policy config field(s) {unknown}")
        for k in ("cameras", "unet_dims"):
            if k in d:
                d[k] = tuple(d[k])
        return cls(**d)

    def save(self, directory: str | Path) -> Path:
        path = Path(directory) / CONFIG_NAME
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return path

    @classmethod
    def load(cls, directory: str | Path) -> PolicyConfig:
        path = Path(directory) / CONFIG_NAME
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing policy config (export the policy first)")
        return cls.from_dict(json.loads(path.read_text()))


@section("policy")
@dataclass(frozen=True)
class PolicyParams(PolicyConfig):
    """params.yaml's `policy` section: PolicyConfig's fields (those set by training excepted)."""

    # actions executed per chunk; per task name, "default" for the others
    n_action_steps: dict[str, int] = field(default_factory=lambda: {"default": 8, "weight_sort": 4})
    # the pads' imprint spreads as policy inputs; per task name, "default" for the others
    tactile_imprint: dict[str, bool] = field(default_factory=lambda: {"default": False})
    tactile_encoder: str = "models/tactile_encoder"  # pretrained TactileViT (config.json + safetensors)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(PolicyConfig):
            if f.metadata.get("set_by_training") and getattr(self, f.name) != _default(f):
                raise ValueError(f"{f.name} is set by training from the task, variant and dataset, not in params.yaml")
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
        if "default" not in self.tactile_imprint:
            raise ValueError("tactile_imprint needs a 'default' entry")
        for task, on in self.tactile_imprint.items():
            if not isinstance(on, bool):
                raise ValueError(f"tactile_imprint.{task}: true or false, got {on!r}")
        down = 2 ** (len(self.unet_dims) - 1)
        if self.horizon % down:
            raise ValueError(f"horizon {self.horizon} must be a multiple of {down} (U-Net downsamplings)")
        if self.num_inference_steps > self.num_train_timesteps:
            raise ValueError("num_inference_steps cannot exceed num_train_timesteps")

    def action_steps_for(self, task: str) -> int:
        return self.n_action_steps.get(task, self.n_action_steps["default"])

    def checkpoint_config(self, task: str, variant: str, **set_by_training_fields: Any) -> PolicyConfig:
        """The PolicyConfig a run of `variant` on `task` saves: these params, the task's action
        steps, and the fields training sets (action_mode, cameras, image_size, n_pads, ...)."""
        mine = {f.name: getattr(self, f.name) for f in dataclasses.fields(PolicyConfig)
                if not f.metadata.get("set_by_training")}
        unknown = sorted(set(set_by_training_fields) - {f.name for f in dataclasses.fields(PolicyConfig)} - set(mine))
        if unknown:
            raise TypeError(f"checkpoint_config: unknown field(s) {unknown}")
        # the imprint is the touch's: a variant without touch keeps its config (and run hash)
        imprint = self.tactile_imprint.get(task, self.tactile_imprint["default"]) and mine["tactile"] != "none"
        mine.update(n_action_steps=self.action_steps_for(task), unet_dims=tuple(self.unet_dims),
                    tactile_imprint=imprint)
        return PolicyConfig(**mine, variant=variant, task=task, **set_by_training_fields)


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default


def variant_policy(policy: PolicyParams, name: str) -> PolicyParams:
    """The `policy` section with variant `name`'s overrides applied."""
    if name not in VARIANTS:
        raise ParamsError(f"unknown policy variant '{name}'; known: {', '.join(VARIANTS)}")
    return dataclasses.replace(policy, **VARIANTS[name])
