"""DVC stage `evaluate` (foreach task): closed-loop trials of each frozen policy on the simulated robot.

    python -m stages.evaluate --task stack [--variant ours] [--trials 2]

Per variant (``evaluate.variants``; left at its default ``[ours]`` it follows
``train.variants`` for the task), ``evaluate.trials`` trials from randomised initial states
whose seeds are disjoint from the demonstrations' (``EvaluateParams.trial_seeds``). Each trial
builds sim.robot_env.RobotWorld (``evaluate.camera_override`` replaces one camera), hands only
its adapters and rig to deploy.runner.Runner with the frozen export
(models/<task>/frozen/<variant>/), and classifies the end with sim.robot_env.truth_success.
Trials run in parallel, one single-threaded process per core (``evaluate.workers``).

Writes metrics/evaluate/<task>.json {variant: {success, process_failure, outcome_failure,
trials}} (fractions), reports/evaluate/<task>/<variant>/trial_XX.mp4 (both cameras side by
side) + trials.json (reason per trial), and reports/evaluate/<task>.md (the table).
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import typer

from ocra_train.config import VARIANT_TITLES
from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.tasks import metrics_path, task_spec

STAGE = "evaluate"
OUTCOMES = ("success", "process_failure", "outcome_failure")
SERIES = ("step_ms", "step_cpu_ms", "perceive_ms", "policy_ms")  # per step; not written to trials.json


def frozen_dir(task: str) -> Path:
    return Path("models") / task / "frozen"


def reports_dir(task: str) -> Path:
    return Path("reports") / STAGE / task


def variants_for(task: str, params) -> list[str]:
    if list(params.variants) != ["ours"]:
        return list(params.variants)
    try:
        return list(load_section("train").variants_for(task))
    except (ParamsError, AttributeError):
        return ["ours"]


def _force_model_or_none():
    try:
        from pipeline.tactile.force_model import load_force_model

        return load_force_model(load_section("tactile_forces"))
    except (FileNotFoundError, OSError, ValueError, ParamsError):
        return None


class SimClock:
    def __init__(self, world) -> None:
        self.world = world

    def now(self) -> float:
        return self.world.now

    def wait(self, dt: float) -> None:
        self.world.advance(dt)


def run_trial(task: str, policy, seed: int, eval_params, deploy_params=None, sim_cfg=None,
              force_model=None, video_path: Path | None = None, spec=None) -> dict:
    """One closed-loop trial; returns the classification and the loop's figures. ``spec``: the
    task's TaskSpec (its grasp and release rule; default: params.yaml's tasks.<task>)."""
    from deploy.interfaces import make_adapter
    from deploy.runner import Runner
    from sim.robot_env import RobotWorld, truth_success

    deploy_params = deploy_params or load_section("deploy")
    world = RobotWorld(task, seed, sim_cfg, eval_params.camera_override)
    t0 = time.perf_counter()
    try:
        rig = world.rig()
        robot = make_adapter("robot", "sim", deploy_params, world=world)
        gripper = make_adapter("gripper", "sim", deploy_params, world=world)
        cams = {c: make_adapter("camera", "sim", deploy_params, world=world, camera=c) for c in rig.camera_names}
        pads = {p: make_adapter("tactile", "sim", deploy_params, world=world, pad=p) for p in rig.tactile_pads}
        runner = Runner(policy, rig, world.scene.prompts, robot, gripper, cams, pads, deploy_params,
                        SimClock(world), force_model=force_model, seed=seed,
                        record_video=video_path is not None, data_fps=world.cfg.fps, spec=spec or task_spec(task))
        res = runner.run(eval_params.max_trial_s)
        verdict = truth_success(world, res.stop_reason, res.completed)
        if video_path is not None and res.frames:
            from pipeline.video import write_video

            video_path.parent.mkdir(parents=True, exist_ok=True)
            write_video(video_path, np.stack(res.frames), fps=deploy_params.rate_hz, crf=23, pix_fmt="yuv420p")
    finally:
        world.close()
    ms = np.asarray(res.step_ms) if res.step_ms else np.zeros(1)
    cpu = np.asarray(res.step_cpu_ms) if res.step_cpu_ms else np.zeros(1)
    return {"seed": seed, "outcome": verdict["outcome"], "reason": verdict["reason"],
            "stop_detail": res.stop_detail, "completed": res.completed, "steps": res.steps,
            "sim_s": world.now, "wall_s": time.perf_counter() - t0, "grip_feedback": res.grip_feedback,
            "control_step_ms_p50": float(np.percentile(ms, 50)), "control_step_ms_p95": float(np.percentile(ms, 95)),
            "control_step_cpu_ms_p50": float(np.percentile(cpu, 50)),
            "control_step_cpu_ms_p95": float(np.percentile(cpu, 95)),
            "perceive_ms_p50": _p50(res.perceive_ms), "policy_ms_p50": _p50(res.policy_ms),
            "sense_ms_p50": _p50(res.sense_ms), "step_ms": list(res.step_ms), "step_cpu_ms": list(res.step_cpu_ms),
            "perceive_ms": list(res.perceive_ms), "policy_ms": list(res.policy_ms), "events": res.events, "placed": verdict["placed"]}


def _p50(x) -> float | None:
    return float(np.percentile(x, 50)) if len(x) else None


def summarize(trials: list[dict]) -> dict:
    n = len(trials)
    out = {k: sum(t["outcome"] == k for t in trials) / n for k in OUTCOMES}
    out["trials"] = n
    return out


def table_markdown(task: str, metrics: dict, trials: dict) -> str:
    lines = [f"# Closed-loop evaluation: {task}", "", "| Method | Success | Proc. Fail. | Out. Fail. | Trials |",
             "|---|---|---|---|---|"]
    for v, m in metrics.items():
        lines.append(f"| {VARIANT_TITLES.get(v, v)} | {m['success']:.0%} | {m['process_failure']:.0%} | "
                     f"{m['outcome_failure']:.0%} | {m['trials']} |")
    lines += ["", "Failures:", ""]
    for v, ts in trials.items():
        for i, t in enumerate(ts):
            if t["outcome"] != "success":
                lines.append(f"- {v} trial {i:02d} (seed {t['seed']}): {t['outcome']}: {t['reason']}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class TrialJob:
    task: str
    variant: str
    index: int
    seed: int
    model_dir: Path
    params: object  # EvaluateParams
    deploy_params: object
    sim_cfg: object
    video_path: Path | None


_LOADED: dict = {}  # per process: frozen policies and the force model, loaded once


def _cached(key, load):
    if key not in _LOADED:
        _LOADED[key] = load()
    return _LOADED[key]


def run_trial_job(job: TrialJob) -> dict:
    """One trial in a worker process (module-level so the process pool can pickle it)."""
    from deploy.runner import load_frozen

    policy = _cached(("policy", str(job.model_dir)), lambda: load_frozen(job.model_dir))
    force_model = _cached("force_model", _force_model_or_none)
    t = run_trial(job.task, policy, job.seed, job.params, job.deploy_params, job.sim_cfg, force_model, job.video_path)
    print(f"{job.task}/{job.variant} trial {job.index:02d} (seed {job.seed}): {t['outcome']} - {t['reason']} "
          f"[{t['steps']} steps, {t['wall_s']:.0f} s]", file=sys.stderr)
    return t


def run(task: str, params=None, variants: list[str] | None = None, models: Path | None = None,
        metrics_file: Path | None = None, reports: Path | None = None, sim_cfg=None, deploy_params=None) -> dict:
    """Every trial of every variant (in parallel: `evaluate.workers`), then metrics, trials.json
    and the table. Trials are independent and seeded, so the results don't depend on scheduling."""
    from pipeline.executor import run_map
    from sim.config import load_sim_config

    params = params or load_section(STAGE)
    spec = task_spec(task)
    seeds = params.trial_seeds(spec.seed, spec.episodes)
    names = variants or variants_for(task, params)
    models = Path(models or frozen_dir(task))
    reports = Path(reports or reports_dir(task))
    metrics_file = Path(metrics_file or metrics_path(STAGE, task))
    sim_cfg = sim_cfg or load_sim_config()
    deploy_params = deploy_params or load_section("deploy")
    for name in names:  # fail before any trial if an export is missing
        if not (models / name).is_dir():
            raise FileNotFoundError(f"{models / name}: no frozen policy for variant {name!r} (run the export stage)")
    jobs = [TrialJob(task, name, i, seed, models / name, params, deploy_params, sim_cfg,
                     reports / name / f"trial_{i:02d}.mp4" if params.video else None)
            for name in names for i, seed in enumerate(seeds)]
    results = run_map(run_trial_job, jobs, workers=params.workers, desc=f"evaluate {task}")
    metrics, all_trials = {}, {}
    for name in names:
        trials = [t for job, t in zip(jobs, results) if job.variant == name]
        metrics[name] = summarize(trials)
        all_trials[name] = trials
        (reports / name).mkdir(parents=True, exist_ok=True)
        brief = [{k: v for k, v in t.items() if k not in SERIES} for t in trials]
        (reports / name / "trials.json").write_text(json.dumps(brief, indent=2, default=_json) + "\n")
    store.write_json_metrics(metrics_file, metrics)
    reports.parent.mkdir(parents=True, exist_ok=True)
    (reports.parent / f"{task}.md").write_text(table_markdown(task, metrics, all_trials))
    return metrics


def _json(x):
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         variant: list[str] = typer.Option(None, help="evaluate only these variants"),
         trials: int = typer.Option(None, help="override evaluate.trials")) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)  # the loop is sequential; extra threads only contend on 2 cores
    try:
        params = load_section(STAGE, overrides={"evaluate.trials": trials} if trials else None)
        metrics = run(task, params, variant or None)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    for v, m in metrics.items():
        print(f"{task}/{v}: success {m['success']:.0%}, process failure {m['process_failure']:.0%}, "
              f"outcome failure {m['outcome_failure']:.0%} over {m['trials']} trials", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
