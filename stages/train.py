"""DVC stage `train` (foreach task): train every variant in train.variants, evaluate offline.

    python -m stages.train --task stack [--variant ours]

Reads data/dataset/<task>.zarr (and policy.tactile_encoder for tactile variants). Writes
models/<task>/train/<variant>/ (ocra_train/train.py; persistent, so a killed run resumes from
its last checkpoint; variants train in parallel, one process per core: `train.workers`, or
one after another, each over `train.nproc` DDP processes: ocra_train/distributed.py),
metrics/train/<task>.json keyed by variant {action_trans_err_mm,
action_rot_err_deg, action_force_err_n, train_wall_s, ...} on the held-out episodes, and
plots/train/<task>/<variant>.csv + loss.png (DVC plots).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.tasks import dataset_path, metrics_path, train_dir

STAGE = "train"
METRIC_KEYS = ("action_trans_err_mm", "action_rot_err_deg", "action_force_err_n", "train_wall_s")


def plots_dir(task: str) -> Path:
    return Path("plots") / STAGE / task


def evaluate_variant(run_dir: Path, dataset: Path, stride: int) -> dict:
    """Offline errors of the run's EMA weights, cached in the run folder per (run, stride)."""
    from ocra_policy.weights import EMA_NAME
    from ocra_train.evaluate import evaluate_policy
    from ocra_policy.load import load_policy

    summary = json.loads((run_dir / "summary.json").read_text())
    key = store.hash_params({"run": summary["run_hash"], "stride": stride})
    cache = run_dir / "offline_eval.json"
    if cache.is_file() and json.loads(cache.read_text()).get("key") == key:
        return json.loads(cache.read_text())["metrics"]
    metrics = evaluate_policy(load_policy(run_dir, EMA_NAME), dataset, stride=stride)
    store.write_json_metrics(cache, {"key": key, "metrics": metrics})
    return metrics


@dataclass(frozen=True)
class VariantJob:
    dataset: Path
    run_dir: Path
    policy: object  # PolicyParams
    train: object  # TrainParams
    task: str
    variant: str


def train_job(job: VariantJob) -> dict:
    from ocra_train.train import train_variant

    return train_variant(job.dataset, job.run_dir, job.policy, job.train, job.task, job.variant)


def train_and_evaluate(job: VariantJob) -> tuple[dict, dict]:
    """Train one variant (or find it trained) and evaluate it offline; runs in a worker process."""
    return train_job(job), evaluate_variant(job.run_dir, job.dataset, job.train.eval_stride)


# A variant's cost in plain training steps, from the stop-37 `make demo` log (one core each): a
# step of the RGB encoder costs 1.7 (DP (RGB) 4:48 against DP (w/o OC) 2:49 for 1000 steps on
# Stack); a frozen ViT's pass over the dataset costs ~0.16 steps per frame (Stack's 1080 frames
# 26-27 s at 0.17 s a step, Weight Sort's 2160 frames 54-64 s at 0.16 s), twice with mirrored
# windows. Only the order of the jobs uses it.
RGB_STEP_COST, VIT_STEPS_PER_FRAME = 1.7, 0.16


def dataset_frames(dataset: Path) -> int:
    from ocra_train.windows import open_dataset

    group, _ = open_dataset(dataset)
    ends = group["meta/episode_ends"][...]
    return int(ends[-1]) if len(ends) else 0


def longest_first(names: list[str], policy, train, task: str, frames: int) -> list[str]:
    """The variants, the costliest first, so the last to start on a free core is a short one
    (Weight Sort's four on two cores: 8.1 min in the params' order). Ties keep the params' order,
    which puts Ours before Ours w/o fusion: the second reads the first's ViT features
    (ocra_train.tactile_features) instead of waiting on the same computation beside it."""
    from ocra_policy.config import variant_policy

    steps, passes = train.steps_for(task), (2 if train.mirror_for(task) > 0 else 1)

    def cost(name: str) -> float:
        p = variant_policy(policy, name)
        frozen_vit = p.tactile != "none" and not p.tactile_finetune
        return steps * (RGB_STEP_COST if p.obs == "rgb" else 1.0) + VIT_STEPS_PER_FRAME * frames * passes * frozen_vit

    return sorted(names, key=cost, reverse=True)


def run(task: str, dataset: Path, out_dir: Path, metrics_file: Path, plots: Path,
        policy=None, train=None, variants: list[str] | None = None) -> dict:
    from ocra_train.distributed import barrier, world_from_env
    from ocra_train.loss_curves import plot_losses
    from pipeline.executor import default_workers, run_map

    policy = policy if policy is not None else load_section("policy")
    train = train if train is not None else load_section("train")
    names = variants or train.variants_for(task)
    out_dir, plots = Path(out_dir), Path(plots)
    world = world_from_env()
    if world.main and variants is None and out_dir.is_dir():  # the output mirrors the params list
        for stale in out_dir.iterdir():
            if stale.is_dir() and stale.name not in names:
                shutil.rmtree(stale)
    barrier(world)
    if world.size > 1:  # data-parallel: every rank trains each variant in turn, rank 0 evaluates
        per_variant = dataclasses.replace(train, threads=train.threads or max(1, (os.cpu_count() or 1) // world.size))
        jobs = [VariantJob(Path(dataset), out_dir / name, policy, per_variant, task, name) for name in names]
        done = [train_and_evaluate(job) if world.main else (train_job(job), {}) for job in jobs]
        if not world.main:
            return {}
    else:
        workers = min(train.workers or default_workers(), len(names))
        per_variant = dataclasses.replace(train, threads=train.threads or max(1, (os.cpu_count() or 1) // workers))
        order = longest_first(names, policy, train, task, dataset_frames(dataset))  # results don't depend on it
        jobs = [VariantJob(Path(dataset), out_dir / name, policy, per_variant, task, name) for name in order]
        finished = run_map(train_and_evaluate, jobs, workers=workers, desc=f"train {task}: variants")
        by_name = dict(zip(order, finished))
        done = [by_name[name] for name in names]
    results, curves = {}, {}
    for name, (summary, errors) in zip(names, done):
        results[name] = {**{k: errors.get(k) for k in METRIC_KEYS[:3]}, "train_wall_s": summary.get("train_wall_s"),
                         "final_val_loss": summary["final_val_loss"], "eval_windows": errors.get("eval_windows")}
        curves[name] = (summary["train_loss"], summary["val_loss"])
        plots.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out_dir / name / "loss.csv", plots / f"{name}.csv")
    if variants is not None and Path(metrics_file).is_file():  # a partial run keeps the others' figures
        results = {**json.loads(Path(metrics_file).read_text()), **results}
    store.write_json_metrics(metrics_file, results)
    plot_losses(plots / "loss.png", curves, f"{task}: diffusion loss per variant")
    return results


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         variant: list[str] = typer.Option(None, help="train only these variants (default: train.variants)")) -> None:
    try:
        nproc = load_section("train").nproc
        if nproc > 1 and "WORLD_SIZE" not in os.environ:  # train.nproc: run this stage under torchrun
            from ocra_train.distributed import relaunch

            raise SystemExit(relaunch(nproc, "stages.train", ["--task", task, *[a for v in variant or [] for a in ("--variant", v)]]))
        results = run(task, dataset_path(task), train_dir(task), metrics_path(STAGE, task), plots_dir(task),
                      variants=variant or None)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    for name, m in results.items():  # empty on the ranks other than 0
        print(f"{task}/{name}: trans {m['action_trans_err_mm']:.3g} mm, rot {m['action_rot_err_deg']:.3g} deg, "
              f"force {m['action_force_err_n']:.3g} N, "
              + (f"trained in {m['train_wall_s']:.0f} s" if m.get("train_wall_s") is not None else "found trained")
              if m.get("action_trans_err_mm") is not None else f"{task}/{name}: no held-out episodes", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
