"""The diffusion policy: observation encoders, tactile fusion and a conditional 1-D U-Net.

Per observation step the visual feature (object cloud, scene cloud or RGB) is fused with the
tactile feature (ResFiLM or concat) and joined with the encoded object pose; the
`n_obs_steps` step features, flattened, condition the U-Net that denoises a `horizon`-long
chunk of normalised actions. Training adds noise at a random one of 100 DDPM timesteps and
regresses the noise (or the clean chunk: `prediction_type`); inference runs DDIM for
`num_inference_steps` from seeded Gaussian noise, so a seed and an input fix the output.
Diffusion Policy's convention: the chunk starts at the first observation step and the
`n_action_steps` actions from the current (last observed) step on are executed.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from pipeline.actions import actions_to_poses
from ocra_policy.config import PolicyConfig
from ocra_policy.models.fusion import make_fusion
from ocra_policy.models.point_encoder import PointCloudEncoder
from ocra_policy.models.rgb_encoder import RGBEncoder, crop_images
from ocra_policy.models.tactile_encoder import TactileEncoder, summary_size
from ocra_policy.models.tactile_vit import TactileViTConfig
from ocra_policy.models.unet1d import ConditionalUnet1D
from ocra_policy.normalize import Normalizer
from ocra_policy.observation import (
    ACTION,
    MOTION,
    POINT_CLOUD,
    SCENE_CLOUD,
    STATE,
    TACTILE,
    TACTILE_FEATURES,
    TACTILE_TOTALS,
    image_key,
)
from ocra_policy.window import eval_point_generator, executed_actions, prepare_window, select_points


def _rot6d_to_matrix(r6: torch.Tensor) -> torch.Tensor:
    """Gram-Schmidt, as pipeline.geometry.se3.rot6d_to_matrix (columns c0, c1, c2)."""
    c0 = F.normalize(r6[..., :3], dim=-1)
    c1 = F.normalize(r6[..., 3:6] - (c0 * r6[..., 3:6]).sum(-1, keepdim=True) * c0, dim=-1)
    return torch.stack([c0, c1, torch.cross(c0, c1, dim=-1)], dim=-1)


def observed_motion(states: torch.Tensor) -> torch.Tensor:
    """States (B, S, 9) -> motion between consecutive steps (B, S-1, 9) in relative-action layout
    [p_{k+1} - p_k, rot6d(R_{k+1} R_k^T)] (pipeline.actions)."""
    R = _rot6d_to_matrix(states[..., 3:9])
    dR = R[:, 1:] @ R[:, :-1].transpose(-1, -2)
    dp = states[:, 1:, :3] - states[:, :-1, :3]
    return torch.cat([dp, dR[..., :, 0], dR[..., :, 1]], dim=-1)


def make_scheduler(config: PolicyConfig):
    from diffusers import DDIMScheduler

    return DDIMScheduler(
        num_train_timesteps=config.num_train_timesteps,
        beta_schedule=config.beta_schedule,
        clip_sample=config.clip_sample,
        prediction_type=config.prediction_type,
        set_alpha_to_one=True,
        steps_offset=0,
    )


class DiffusionPolicy(nn.Module):
    def __init__(self, config: PolicyConfig, normalizer: Normalizer | None = None) -> None:
        super().__init__()
        self.config = c = config
        D = c.feature_dim
        base_seed = torch.initial_seed()  # torch.manual_seed(seed) before construction fixes all

        def seeded(offset: int, build):
            # each part draws its initial weights from its own stream, so the parts variants share
            # (U-Net, state encoder, ...) start identical whatever else a variant builds
            with torch.random.fork_rng():
                torch.manual_seed(base_seed + offset)
                return build()

        if c.obs == "rgb":
            # one encoder per camera (Diffusion Policy's recipe: a view is not another view)
            self.rgb_encoders = seeded(1, lambda: nn.ModuleDict({cam: RGBEncoder(D, c.rgb_width) for cam in c.cameras}))
            visual_dim = D * len(c.cameras)
        else:
            self.cloud_encoder = seeded(2, lambda: PointCloudEncoder(4 if c.obs == "object_cloud" else 3, D))
            visual_dim = D
        step_dim = visual_dim
        if c.uses_tactile:
            vit_cfg = TactileViTConfig.from_dict(c.tactile_vit) if c.tactile_vit else TactileViTConfig()
            self.tactile_encoder = seeded(3, lambda: TactileEncoder(
                vit_cfg, visual_dim, c.n_pads, c.tactile_cell_mm, c.tactile_finetune, c.tactile_pooling,
                c.tactile_dropout, c.tactile_imprint
            ))
            self.fusion = seeded(4, lambda: make_fusion(c.fusion, visual_dim, c.resfilm_alpha == "per_channel"))
            step_dim = self.fusion.out_dim
        cond_dim = 0
        if c.use_state:
            self.state_encoder = seeded(5, lambda: nn.Sequential(nn.Linear(c.state_dim, D), nn.ReLU(), nn.Linear(D, D)))
            step_dim += D
            if c.n_obs_steps > 1:
                # the observed motion, explicitly: differencing two absolute poses inside the
                # network is hard when a step moves millimetres across a workspace of decimetres
                self.motion_encoder = seeded(
                    6, lambda: nn.Sequential(nn.Linear(9 * (c.n_obs_steps - 1), D), nn.ReLU(), nn.Linear(D, D))
                )
                cond_dim += D
        cond_dim += c.n_obs_steps * step_dim
        self.unet = seeded(7, lambda: ConditionalUnet1D(
            c.action_dim, cond_dim, c.unet_dims, c.step_embed_dim, c.unet_kernel_size, c.unet_groups
        ))
        self.normalizer = normalizer
        self.scheduler = make_scheduler(c)

    # ------------------------------------------------------------------ observation encoding

    def _cloud(self, key: str, points: torch.Tensor) -> torch.Tensor:
        """(B, S, N, C) -> (B*S, n, C) normalised, n = config.n_points points."""
        B, S, N, C = points.shape
        gen = None if self.training else eval_point_generator()
        points = self.normalizer.normalize(key, select_points(points, self.config.n_points, gen))
        return points.reshape(B * S, -1, C)

    def _normalize_pad_totals(self, features: torch.Tensor) -> torch.Tensor:
        """Tactile features with their trailing pad summaries (totals, spreads) normalised by the train statistics."""
        n = summary_size(self.config.tactile_imprint) * self.config.n_pads
        if TACTILE_TOTALS not in self.normalizer:
            raise KeyError(f"the normaliser has no '{TACTILE_TOTALS}' statistics: retrain this checkpoint")
        return torch.cat([features[..., :-n], self.normalizer.normalize(TACTILE_TOTALS, features[..., -n:])], dim=-1)

    def encode_observation(self, batch: Mapping[str, torch.Tensor], tactile_features: torch.Tensor | None = None) -> torch.Tensor:
        """Observation window tensors (B, n_obs_steps, ...) -> global condition (B, n_obs * step_dim).

        `tactile_features` (B * tactile_obs_steps, feature_dim): the tactile encoder's features
        of the latest steps, given instead of the force fields (the frozen encoder program)."""
        c = self.config
        if c.obs == "rgb":
            feats = []
            for cam in c.cameras:
                img = batch[image_key(cam)]  # (B, S, H, W, 3) uint8
                B, S = img.shape[:2]
                x = img.reshape(B * S, *img.shape[2:]).permute(0, 3, 1, 2).float() / 255.0
                x = crop_images(x, c.rgb_crop, random=self.training)
                feats.append(self.rgb_encoders[cam](x).reshape(B, S, -1))
            visual = torch.cat(feats, dim=-1)
        else:
            key = POINT_CLOUD if c.obs == "object_cloud" else SCENE_CLOUD
            pts = batch[key]
            B, S = pts.shape[:2]
            visual = self.cloud_encoder(self._cloud(key, pts)).reshape(B, S, -1)
        parts = [visual]
        if c.uses_tactile:
            # touch enters the latest `tactile_obs_steps` steps; earlier steps stay vision-only
            # (the ViT is the costliest part of a chunk: ~8 ms per pad-frame on 2 cores)
            k = c.tactile_obs_steps
            if tactile_features is not None:
                f = tactile_features
            elif TACTILE_FEATURES in batch:
                f = batch[TACTILE_FEATURES][:, S - k :].reshape(B * k, -1)
            else:
                tac = batch[TACTILE][:, S - k :]
                f = self.tactile_encoder.vit_features(tac.reshape(B * k, *tac.shape[2:]))
            f_t = self.tactile_encoder(self._normalize_pad_totals(f))
            fused = self.fusion(visual[:, S - k :], f_t.reshape(B, k, -1))
            earlier = visual[:, : S - k]
            if fused.shape[-1] != visual.shape[-1]:  # concat: no touch = zeros in the touch half
                earlier = torch.cat([earlier, torch.zeros_like(earlier)], dim=-1)
            parts = [torch.cat([earlier, fused], dim=1)]
        if not c.use_state:
            return torch.cat(parts, dim=-1).reshape(B, -1)
        state = batch[STATE]
        parts.append(self.state_encoder(self.normalizer.normalize(STATE, state)))
        cond = torch.cat(parts, dim=-1).reshape(B, -1)
        if c.n_obs_steps > 1:
            motion = self.normalizer.normalize(MOTION, observed_motion(state))
            cond = torch.cat([cond, self.motion_encoder(motion.reshape(B, -1))], dim=-1)
        return cond

    # ------------------------------------------------------------------ training

    def compute_loss(self, batch: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Diffusion loss of a batch: observation windows + `action` (B, horizon, action_dim), raw units."""
        cond = self.encode_observation(batch)
        actions = self.normalizer.normalize(ACTION, batch[ACTION])
        noise = torch.randn_like(actions)
        t = torch.randint(0, self.config.num_train_timesteps, (actions.shape[0],), dtype=torch.long)
        noisy = self.scheduler.add_noise(actions, noise, t)
        pred = self.unet(noisy, t, cond)
        target = noise if self.config.prediction_type == "epsilon" else actions
        return F.mse_loss(pred, target)

    # ------------------------------------------------------------------ inference

    @torch.inference_mode()
    def sample_chunk(self, batch: Mapping[str, torch.Tensor], generator: torch.Generator,
                     pause_point: Callable[[], None] | None = None) -> torch.Tensor:
        """Full denoised chunk (B, horizon, action_dim) in raw units; ``pause_point`` is called
        before each network call (deploy's planner waits there while a control step runs)."""
        pause_point = pause_point or (lambda: None)
        pause_point()
        cond = self.encode_observation(batch)
        c = self.config
        x = torch.randn((cond.shape[0], c.horizon, c.action_dim), generator=generator)
        self.scheduler.set_timesteps(c.num_inference_steps)
        for t in self.scheduler.timesteps:
            pause_point()
            out = self.unet(x, t, cond)
            x = self.scheduler.step(out, t, x, generator=generator).prev_sample
        return self.normalizer.unnormalize(ACTION, x)

    def prepare_observation(self, observation: Mapping[str, object]) -> tuple[dict[str, torch.Tensor], bool]:
        """numpy/tensor window (n_obs, ...) or batch (B, n_obs, ...) -> batched tensors; True if batched."""
        return prepare_window(self.config, observation)

    def predict(self, observation: Mapping[str, object], seed: int = 0, generator: torch.Generator | None = None,
                pause_point: Callable[[], None] | None = None) -> np.ndarray:
        """Action chunk to execute, (n_action_steps, action_dim) float32 in raw units.

        `observation` maps the keys of `config.input_keys` to windows of n_obs_steps steps
        (oldest first; a leading batch axis gives (B, n_action_steps, action_dim)). The same
        seed (or generator state) and input give the same actions.
        """
        if self.normalizer is None:
            raise RuntimeError("policy has no normaliser (load it with ocra_train.load_policy)")
        was_training = self.training
        if was_training:  # eval()/train() walk every module: skip them in the deploy loop
            self.eval()
        try:
            batch, batched = self.prepare_observation(observation)
            gen = generator if generator is not None else torch.Generator().manual_seed(seed)
            chunk = self.sample_chunk(batch, gen, pause_point)
        finally:
            if was_training:
                self.train()
        return executed_actions(chunk, self.config, batched)

    def actions_to_poses(self, T_world_object_now, actions) -> tuple[np.ndarray, np.ndarray]:
        """Target object poses (n, 4, 4) and grip forces (n,) for a predicted chunk."""
        return actions_to_poses(T_world_object_now, actions, self.config.action_mode)

    # ------------------------------------------------------------------ parameters

    def trainable_state(self) -> dict[str, torch.Tensor]:
        return {k: v for k, v in self.named_parameters() if v.requires_grad}
