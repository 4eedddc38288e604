"""DDIM sampling (eta = 0) in plain torch: the frozen policy's denoising loop, without diffusers.

The same arithmetic, in the same float32 order, as the diffusers DDIMScheduler the eager
policy and training use (ocra_policy.policy.make_scheduler: `set_alpha_to_one=True`,
`steps_offset=0`, "leading" timestep spacing, clipping of the predicted clean sample to
[-1, 1] when `clip_sample`), so a frozen export reproduces the eager policy's actions; a test
(tests/ocra_policy/test_frozen.py) compares the two schedulers step by step. With eta = 0
the update is deterministic: the seed only draws the starting noise.

    x_t -> x0 = model output ("sample") or (x_t - sqrt(1 - a_t) eps) / sqrt(a_t) ("epsilon")
    x0  -> clamp(x0, -1, 1)
    eps = (x_t - sqrt(a_t) x0) / sqrt(1 - a_t)   ("sample"; "epsilon": the model output)
    x_{t-k} = sqrt(a_{t-k}) x0 + sqrt(1 - a_{t-k}) eps     (a_{-k} = 1: the last step returns x0)
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ocra_policy.config import PolicyConfig

# diffusers' defaults for the linear schedules (make_scheduler does not set them)
BETA_START, BETA_END = 0.0001, 0.02
MAX_BETA = 0.999


def betas(schedule: str, n: int) -> torch.Tensor:
    """The training noise schedule: (n,) float32 betas, as diffusers builds them."""
    if schedule == "linear":
        return torch.linspace(BETA_START, BETA_END, n, dtype=torch.float32)
    if schedule == "scaled_linear":
        return torch.linspace(BETA_START**0.5, BETA_END**0.5, n, dtype=torch.float32) ** 2
    if schedule == "squaredcos_cap_v2":  # cosine alpha-bar (Nichol & Dhariwal), betas capped at 0.999

        def alpha_bar(t: float) -> float:
            return math.cos((t + 0.008) / 1.008 * math.pi / 2) ** 2

        out = [min(1 - alpha_bar((i + 1) / n) / alpha_bar(i / n), MAX_BETA) for i in range(n)]
        return torch.tensor(out, dtype=torch.float32)
    raise ValueError(f"beta_schedule {schedule!r} is not supported; use linear, scaled_linear or squaredcos_cap_v2")


class DDIMSampler:
    """`timesteps` to visit (descending) and `step(model_output, t, x_t) -> x_{t-k}`."""

    def __init__(self, config: PolicyConfig) -> None:
        n, k = config.num_train_timesteps, config.num_inference_steps
        if not 1 <= k <= n:
            raise ValueError(f"num_inference_steps {k} must be in 1..num_train_timesteps ({n})")
        self.alphas_cumprod = torch.cumprod(1.0 - betas(config.beta_schedule, n), dim=0)
        self.final_alpha_cumprod = torch.tensor(1.0)
        self.step_ratio = n // k
        self.timesteps = torch.from_numpy((np.arange(0, k) * self.step_ratio).round()[::-1].copy().astype(np.int64))
        self.prediction_type = config.prediction_type
        self.clip_sample = config.clip_sample

    def step(self, model_output: torch.Tensor, t: torch.Tensor, sample: torch.Tensor) -> torch.Tensor:
        prev_t = t - self.step_ratio
        alpha_prod_t = self.alphas_cumprod[t]
        alpha_prod_prev = self.alphas_cumprod[prev_t] if prev_t >= 0 else self.final_alpha_cumprod
        beta_prod_t = 1 - alpha_prod_t
        if self.prediction_type == "epsilon":
            x0 = (sample - beta_prod_t ** (0.5) * model_output) / alpha_prod_t ** (0.5)
            eps = model_output
        else:  # "sample"
            x0 = model_output
            eps = (sample - alpha_prod_t ** (0.5) * x0) / beta_prod_t ** (0.5)
        if self.clip_sample:
            x0 = x0.clamp(-1.0, 1.0)
        return alpha_prod_prev ** (0.5) * x0 + (1 - alpha_prod_prev) ** (0.5) * eps
