"""Train one policy variant on a built dataset: deterministic, resumable, with EMA and loss curves.

Determinism: the model is initialised under `train.seed`, the batch of step s is a slice of
an epoch permutation seeded by (seed, epoch), and all other randomness of step s (noise,
diffusion timesteps, point subsets, crops) is drawn after seeding the global RNG with
(seed, s). So a run is a pure function of (dataset, params, seed) and a resumed run takes
exactly the steps an uninterrupted one would have.

Speed: a frozen tactile ViT is run once per dataset frame up front and its features cached,
instead of once per sample per step (and shared with the task's other variants that have the
same ViT: ocra_train.tactile_features).

Output folder (models/<task>/train/<variant>/): config.json, model.safetensors (training
weights), ema.safetensors (EMA weights, what evaluation and export use),
normalizer.safetensors, loss.csv / loss.png, summary.json; checkpoint/ while running.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from pipeline import store
from pipeline.progress import progress_bar
from ocra_train.augment import TACTILE_FEATURES_MIRRORED, mirror_camera_pairs, mirror_force_fields, mirror_x
from ocra_train.checkpoint import load_checkpoint, save_checkpoint
from ocra_train.keyframes import training_epoch_rows
from ocra_train.loss_curves import plot_losses, write_loss_csv
from ocra_train.tactile_features import cache_tactile_features
from ocra_policy.weights import EMA_NAME, NORMALIZER_NAME, WEIGHTS_NAME, save_weights
from ocra_train.config import TrainParams
from ocra_train.distributed import World, barrier, check_batch, global_loss, loss_function, rank_rows, step_seed, world_from_env
from ocra_policy.config import PolicyConfig, PolicyParams, variant_policy
from ocra_policy.normalize import Normalizer
from ocra_policy.observation import ACTION, MOTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, TACTILE_FEATURES, TACTILE_TOTALS
from ocra_policy.policy import DiffusionPolicy
from ocra_train.windows import PolicyDataset, open_dataset, read_stats, tactile_totals_stats

SUMMARY_NAME = "summary.json"
TIMING_KEYS = ("train_wall_s", "train_cpu_s")  # returned by train_variant, kept out of summary.json
NORMALIZER_MODES = {ACTION: "min_max", STATE: "min_max", POINT_CLOUD: "min_max", SCENE_CLOUD: "min_max", MOTION: "min_max"}


def policy_config(policy: PolicyParams, dataset_attrs: dict, task: str, variant: str) -> PolicyConfig:
    """The checkpoint's config from the variant's params and what the dataset says about its data."""
    from ocra_policy.models.tactile_vit import TactileViTConfig

    vit: dict = {}
    if policy.tactile != "none":
        if not dataset_attrs.get("has_tactile"):
            raise ValueError(f"variant {variant} needs tactile data, but the {task} dataset has none")
        cfg_path = Path(policy.tactile_encoder) / "config.json"
        if policy.tactile == "pretrained" or cfg_path.is_file():
            if not cfg_path.is_file():
                raise FileNotFoundError(
                    f"{cfg_path}: no pretrained tactile encoder; run `dvc repro tactile_pretrain` "
                    "or set policy.tactile_encoder"
                )
            vit = TactileViTConfig.from_dict(json.loads(cfg_path.read_text())).to_dict()
        else:
            vit = TactileViTConfig().to_dict()
    return policy.checkpoint_config(
        task, variant, action_mode=dataset_attrs["action_mode"], cameras=tuple(dataset_attrs["cameras"]),
        image_size=dataset_attrs["image_size"], n_pads=max(1, dataset_attrs.get("n_pads", 2)),
        tactile_cell_mm=dataset_attrs.get("tactile_cell_mm", 0.4), tactile_vit=vit,
    )


def build_policy(config: PolicyConfig, dataset_path: Path, tactile_checkpoint: str, seed: int) -> DiffusionPolicy:
    stats, modes = read_stats(dataset_path), dict(NORMALIZER_MODES)
    if config.uses_tactile:
        # mean/std: the weight's shear (0.6 N empty vs 3 N weighted on Weight Sort) becomes a
        # unit-scale input beside the grip's 5-9 N normal force instead of a few hundredths
        stats[TACTILE_TOTALS] = tactile_totals_stats(dataset_path, config.tactile_imprint, config.tactile_cell_mm)
        modes[TACTILE_TOTALS] = "mean_std"
    norm = Normalizer.from_stats(stats, modes, identity_features={POINT_CLOUD: [3]}, pinned=[ACTION])
    torch.manual_seed(seed)
    policy = DiffusionPolicy(config, norm)
    if config.uses_tactile:
        from ocra_policy.models.tactile_encoder import load_vit

        policy.tactile_encoder.load_vit_weights(load_vit(config.tactile, tactile_checkpoint, seed=seed))
    return policy


class EMA:
    """Exponential moving average of the trainable weights (Diffusion Policy's warm-up schedule)."""

    def __init__(self, model: DiffusionPolicy, power: float, max_decay: float) -> None:
        self.model = copy.deepcopy(model).eval()
        self.model.requires_grad_(False)
        self.power, self.max_decay = power, max_decay
        self.pairs = [(e, p) for e, p in zip(self.model.parameters(), model.parameters()) if p.requires_grad]

    def decay(self, step: int) -> float:
        return 0.0 if step <= 0 else min(self.max_decay, 1.0 - (1.0 + step) ** -self.power)

    @torch.no_grad()
    def update(self, step: int) -> None:
        d = self.decay(step)
        for e, p in self.pairs:
            e.mul_(d).add_(p.detach(), alpha=1.0 - d)


def lr_factor(step: int, warmup: int, total: int) -> float:
    if step < warmup:
        return (step + 1) / warmup
    return 0.5 * (1.0 + math.cos(math.pi * min(1.0, (step - warmup) / max(1, total - warmup))))


def mirror_fraction(config: PolicyConfig, train: TrainParams) -> float:
    """The fraction of this variant's windows mirrored (ocra_train.augment): alike for every variant."""
    return train.mirror_for(config.task)


# What a mirrored run's images and touch get (ocra_train.augment); part of the run hash of the
# variants it concerns, so a change re-trains them: 2 = images flipped with the cameras swapped,
# pads swapped with their rows reversed and shear_y negated (1: images and touch as recorded)
MIRROR_INPUTS_VERSION = 2
# the RGB encoder's recipe (ocra_policy/models/rgb_encoder.py): 2 = one encoder per camera with a
# linear keypoint head (Diffusion Policy's), 1 = one shared encoder with an MLP head
RGB_ENCODER_VERSION = 2


def frozen_tactile_features(policy: DiffusionPolicy, config: PolicyConfig, ds_train: PolicyDataset,
                            ds_val: PolicyDataset, mirror: float) -> dict[str, torch.Tensor]:
    """With a frozen tactile ViT, its features per dataset frame (and of the mirrored fields when
    windows are mirrored) replace the force fields in both splits; {} otherwise."""
    if not config.uses_tactile or config.tactile_finetune:
        return {}
    # both splits index the same global frames, so one cache serves both
    extra = {TACTILE_FEATURES: cache_tactile_features(policy, ds_train.data)}
    if mirror > 0:
        mirrored = {TACTILE: mirror_force_fields(ds_train.data[TACTILE])}
        extra[TACTILE_FEATURES_MIRRORED] = cache_tactile_features(policy, mirrored)
    for ds in (ds_train, ds_val):
        ds.obs_keys = [k for k in ds.obs_keys if k != TACTILE]
    ds_train.data.pop(TACTILE)  # shared by both splits
    return extra


def make_optimizer(policy: DiffusionPolicy, params: list, train: TrainParams) -> torch.optim.Optimizer:
    # ResFiLM's alpha starts at 0 and grows only once gamma/beta have found a useful direction
    # (a saddle at 0); a larger step for this one scalar lets touch in within a short CPU run
    # (synthetic Weight Sort, 1000 steps: |alpha| 0.04 with the base rate, 0.13 with 10x)
    alpha = [p for n, p in policy.named_parameters() if n == "fusion.alpha" and p.requires_grad]
    groups = [{"params": [p for p in params if all(p is not a for a in alpha)], "lr_scale": 1.0}]
    if alpha:
        groups.append({"params": alpha, "lr_scale": train.alpha_lr_scale, "weight_decay": 0.0})
    return torch.optim.AdamW(groups, lr=train.lr, weight_decay=train.weight_decay, betas=(0.95, 0.999))


def run_hash(config: PolicyConfig, train: TrainParams, dataset_path: Path, encoder: Path | None = None) -> str:
    """What a finished run is reused for: its config, the train params that change the result,
    the dataset and, for variants that start from it, the pretrained tactile encoder."""
    skip = ("variants", "mirror_x", "threads", "workers", "checkpoint_every", "nproc", "keyframe_repeat",
            "keyframe_quantile")
    tp = {k: v for k, v in train.__dict__.items() if k not in skip}
    tp["steps"] = train.steps_for(config.task)  # this run's own count: other tasks' runs keep their hash
    mirror = mirror_fraction(config, train)
    if mirror > 0:  # only this run's own fraction: a run without it keeps its hash
        tp["mirror_x"] = mirror
    repeat = train.keyframe_repeat_for(config.task)
    if repeat > 0:  # likewise: a run without keyframes keeps its hash
        tp["keyframes"] = {"repeat": repeat, "quantile": train.keyframe_quantile}
    key = {"config": config.to_dict(), "train": tp, "dataset": store.hash_path(dataset_path)}
    if mirror > 0 and (config.obs == "rgb" or config.uses_tactile):
        key["mirror_inputs"] = MIRROR_INPUTS_VERSION
    if config.obs == "rgb":
        key["rgb_encoder"] = RGB_ENCODER_VERSION
    if config.tactile == "pretrained" and encoder is not None:
        key["encoder"] = store.hash_path(Path(encoder))
    return store.hash_params(key)


def camera_mirror_pairs(config: PolicyConfig, mirror: float, rig) -> dict[str, str] | None:
    """The cameras' mirror twins for a mirrored RGB variant (the task's rig: raw/<task>/rig.json).
    Episodes with their own rig.json (randomised or moved rigs) are refused: the task's twins
    are not theirs."""
    if mirror <= 0 or config.obs != "rgb":
        return None
    if rig is None:
        from pipeline.formats import read_rig
        from pipeline.tasks import raw_dir

        own = sorted(p.parent.name for p in (raw_dir(config.task) / "episodes").glob("*/rig.json"))
        if own:
            raise ValueError(f"mirror_x: {len(own)} episode(s) of {raw_dir(config.task)} (e.g. {own[0]}) have their "
                             "own rig.json: their images can't be mirrored through the task's rig; set "
                             f"train.mirror_x to 0 for {config.task}")
        rig = read_rig(raw_dir(config.task))
    return mirror_camera_pairs(rig, config.cameras)


def _batch_rows(rows: int | torch.Tensor, batch_size: int, seed: int, step: int) -> torch.Tensor:
    """The step's batch from an epoch's shuffle of `rows`: a window count (each window once), or
    the rows an epoch draws from (ocra_train.keyframes.epoch_rows: keyframes repeated)."""
    n = rows if isinstance(rows, int) else len(rows)
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(seed * 1_000_003 + epoch))
    batch = perm[k * batch_size : (k + 1) * batch_size]
    return batch if isinstance(rows, int) else rows[batch]


@torch.no_grad()
def validation_loss(policy: DiffusionPolicy, val: PolicyDataset, extra: dict, seed: int, max_batches: int = 4) -> float | None:
    if len(val) == 0:
        return None
    was = policy.training
    policy.eval()
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        rows = torch.randperm(len(val))[: 64 * max_batches]
        losses = [policy.compute_loss(val.batch(r, extra)).item() for r in rows.split(64)]
    policy.train(was)
    return float(np.mean(losses))


def train_variant(
    dataset_path: str | Path,
    out_dir: str | Path,
    policy_params: PolicyParams,
    train: TrainParams,
    task: str,
    variant: str,
    rig=None,
    world: World | None = None,
) -> dict:
    """Train `variant` (a name in ocra_policy.config.VARIANTS); returns summary.json's content,
    plus this call's `train_wall_s` and `train_cpu_s` when it trained (not when it found the run
    done).
    `rig`: the task's rig, for mirroring an RGB variant's cameras (default: raw/<task>/rig.json).
    `world`: the data-parallel processes (ocra_train.distributed; default: torchrun's, or one)."""
    dataset_path, out_dir = Path(dataset_path), Path(out_dir)
    world = world or world_from_env()
    check_batch(train.batch_size, world)
    torch.set_num_threads(train.threads or max(1, (os.cpu_count() or 1) // world.size))
    t_start, cpu_start = time.perf_counter(), time.process_time()
    group, attrs = open_dataset(dataset_path)
    config = policy_config(variant_policy(policy_params, variant), attrs, task, variant)
    rh = run_hash(config, train, dataset_path, policy_params.tactile_encoder)
    done = out_dir / SUMMARY_NAME
    if done.is_file() and json.loads(done.read_text()).get("run_hash") == rh:
        if world.main:  # a finished run keeps no checkpoint: one here is an interrupted other run's
            shutil.rmtree(out_dir / "checkpoint", ignore_errors=True)
        return json.loads(done.read_text())
    policy = build_policy(config, dataset_path, policy_params.tactile_encoder, train.seed)
    keys = [*config.input_keys, ACTION]
    ds_train = PolicyDataset(dataset_path, "train", keys, config.horizon, config.n_obs_steps, config.n_action_steps)
    ds_val = PolicyDataset(dataset_path, "val", keys, config.horizon, config.n_obs_steps, config.n_action_steps, share=ds_train)
    mirror = mirror_fraction(config, train)
    extra = frozen_tactile_features(policy, config, ds_train, ds_val, mirror)
    params = [p for p in policy.parameters() if p.requires_grad]
    opt = make_optimizer(policy, params, train)
    ema = EMA(policy, train.ema_power, train.ema_max_decay)
    ckpt_dir = out_dir / "checkpoint"
    state = load_checkpoint(ckpt_dir, policy, ema.model, opt, rh) or {
        "run_hash": rh, "step": 0, "train_loss": [], "val_loss": [], "wall_s": 0.0, "cpu_s": 0.0
    }
    wall_before, cpu_before = state["wall_s"], state.get("cpu_s", 0.0)

    def save(done_steps: int) -> None:
        state.update(step=done_steps, wall_s=wall_before + time.perf_counter() - t_start,
                     cpu_s=cpu_before + time.process_time() - cpu_start)
        save_checkpoint(ckpt_dir, policy, ema.model, opt, state)

    epoch, n_keyframes = training_epoch_rows(group, ds_train.windows, config.n_obs_steps,
                                             config.n_action_steps, train.keyframe_quantile,
                                             train.keyframe_repeat_for(task))
    loop = _Loop(policy, ema, opt, params, ds_train, ds_val, extra, mirror, camera_mirror_pairs(config, mirror, rig),
                 world, train.steps_for(task), epoch)
    loop.run(train, state, save, f"train {task}/{variant}")
    wall = wall_before + time.perf_counter() - t_start  # across resumed sessions
    # CPU seconds of this process: on a shared machine wall time also counts other jobs
    cpu = cpu_before + time.process_time() - cpu_start
    summary = {"run_hash": rh, "task": task, "variant": variant, "steps": loop.steps, "train_wall_s": wall,
               "train_cpu_s": cpu, "threads": torch.get_num_threads(), **_final_losses(state),
               "train_windows": len(ds_train), "val_windows": len(ds_val), "alpha": _resfilm_alpha(ema.model),
               **({"keyframe_windows": n_keyframes} if n_keyframes else {}),
               "train_loss": state["train_loss"], "val_loss": state["val_loss"]}
    if world.size > 1:  # one process's summary stays as it was
        summary["processes"] = world.size
    if world.main:
        save_run(out_dir, config, policy, ema.model, state, f"{task} / {variant}")
        # the run folder is a DVC output: a timing in it would change its hash on every run
        store.write_json_metrics(done, {k: v for k, v in summary.items() if k not in TIMING_KEYS})
        shutil.rmtree(ckpt_dir, ignore_errors=True)
    barrier(world)  # every rank returns once the run folder is complete
    return summary


@dataclass
class _Loop:
    """The optimisation steps of one run (on this rank of `world`)."""

    policy: DiffusionPolicy
    ema: EMA
    opt: torch.optim.Optimizer
    params: list
    ds_train: PolicyDataset
    ds_val: PolicyDataset
    extra: dict
    mirror: float
    camera_pairs: dict | None
    world: World
    steps: int  # the task's (TrainParams.steps_for)
    epoch: int | torch.Tensor  # what an epoch draws from (_batch_rows)

    def step(self, train: TrainParams, step: int, loss_fn) -> float:
        """One optimiser step; returns the global batch's loss."""
        torch.manual_seed(step_seed(train.seed, step, self.world))
        for g in self.opt.param_groups:
            g["lr"] = train.lr * g["lr_scale"] * lr_factor(step, train.warmup_steps, self.steps)
        rows, weight = rank_rows(_batch_rows(self.epoch, train.batch_size, train.seed, step), self.world)
        batch = self.ds_train.batch(rows, self.extra)
        if self.mirror > 0:
            batch = mirror_x(batch, torch.rand(len(batch[ACTION])) < self.mirror, self.camera_pairs)
        batch.pop(TACTILE_FEATURES_MIRRORED, None)
        loss = loss_fn(batch)
        if weight != 1.0:  # an uneven split: this rank's share of the global mean
            loss = loss * weight
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)
        self.opt.step()
        self.ema.update(step + 1)
        return global_loss(loss.item(), self.world)

    def run(self, train: TrainParams, state: dict, save, desc: str) -> None:
        """Steps state["step"] .. self.steps, logging into `state`; `save(steps)` checkpoints (rank 0)."""
        val_extra = {k: v for k, v in self.extra.items() if k != TACTILE_FEATURES_MIRRORED}
        loss_fn = loss_function(self.policy, self.world)
        self.policy.train()
        window_losses: list[float] = []
        with progress_bar(desc, total=self.steps) as advance:
            advance(state["step"])
            for step in range(state["step"], self.steps):
                window_losses.append(self.step(train, step, loss_fn))
                done_steps = step + 1
                if done_steps % train.log_every == 0 or done_steps == self.steps:
                    state["train_loss"].append([done_steps, float(np.mean(window_losses))])
                    window_losses = []
                if self.world.main and (done_steps % train.val_every == 0 or done_steps == self.steps):
                    vl = validation_loss(self.ema.model, self.ds_val, val_extra, train.seed)
                    if vl is not None:
                        state["val_loss"].append([done_steps, vl])
                if self.world.main and done_steps % train.checkpoint_every == 0 and done_steps < self.steps:
                    save(done_steps)
                advance()


def save_run(out_dir: Path, config: PolicyConfig, policy: DiffusionPolicy, ema_model: DiffusionPolicy,
             state: dict, title: str) -> None:
    """The run folder's config, weights, EMA weights, normaliser and loss curves."""
    out_dir.mkdir(parents=True, exist_ok=True)
    config.save(out_dir)
    save_weights(policy, out_dir / WEIGHTS_NAME)
    save_weights(ema_model, out_dir / EMA_NAME)
    policy.normalizer.save(out_dir / NORMALIZER_NAME)
    write_loss_csv(out_dir / "loss.csv", state["train_loss"], state["val_loss"])
    plot_losses(out_dir / "loss.png", {config.variant: (state["train_loss"], state["val_loss"])}, title)


def _final_losses(state: dict) -> dict:
    return {"final_train_loss": state["train_loss"][-1][1] if state["train_loss"] else None,
            "final_val_loss": state["val_loss"][-1][1] if state["val_loss"] else None}


def _resfilm_alpha(policy: DiffusionPolicy) -> float | None:
    alpha = getattr(getattr(policy, "fusion", None), "alpha", None)
    return None if alpha is None else float(alpha.detach().abs().mean())
