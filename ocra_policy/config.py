"""PolicyConfig: everything needed to rebuild a trained policy, saved as config.json.

The configuration/modeling split follows LeRobot: this file has no torch code, so a reader
(or deploy) can inspect a checkpoint's horizons, inputs and action layout without the model.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.actions import ACTION_DIM, STATE_DIM
from ocra_policy.observation import POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key

POLICY_SCHEMA = "ocra.policy/1"
CONFIG_NAME = "config.json"


@dataclass(frozen=True)
class PolicyConfig:
    variant: str = "ours"
    task: str = ""
    obs: str = "object_cloud"  # object_cloud | scene_cloud | rgb
    tactile: str = "pretrained"  # pretrained | scratch | none
    fusion: str = "resfilm"  # resfilm | concat
    resfilm_alpha: str = "scalar"  # scalar | per_channel
    tactile_finetune: bool = False
    tactile_obs_steps: int = 1  # the latest observation steps that carry touch
    use_state: bool = True
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    action_mode: str = "relative"  # see pipeline.actions
    action_dim: int = ACTION_DIM
    state_dim: int = STATE_DIM
    n_points: int = 128
    feature_dim: int = 64
    cameras: tuple[str, ...] = ("cam0", "cam1")
    image_size: int = 84
    rgb_width: int = 8
    rgb_crop: int = 76
    n_pads: int = 2
    tactile_cell_mm: float = 0.4
    tactile_vit: dict[str, Any] = field(default_factory=dict)  # TactileViTConfig.to_dict()
    unet_dims: tuple[int, ...] = (32, 64, 128)
    unet_kernel_size: int = 5
    unet_groups: int = 8
    step_embed_dim: int = 64
    num_train_timesteps: int = 100
    num_inference_steps: int = 10
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "sample"
    clip_sample: bool = True

    def __post_init__(self) -> None:
        for name, allowed in (
            ("obs", ("object_cloud", "scene_cloud", "rgb")),
            ("tactile", ("pretrained", "scratch", "none")),
            ("fusion", ("resfilm", "concat")),
            ("action_mode", ("relative", "absolute")),
            ("prediction_type", ("epsilon", "sample")),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"PolicyConfig.{name}={getattr(self, name)!r}; expected one of {allowed}")
        if not 1 <= self.tactile_obs_steps <= self.n_obs_steps:
            raise ValueError("tactile_obs_steps must be between 1 and n_obs_steps")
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

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["cameras"], d["unet_dims"] = list(self.cameras), list(self.unet_dims)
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
