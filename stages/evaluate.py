"""DVC stage `evaluate` (foreach task): closed-loop trials of each frozen policy on the simulated robot.

    python -m stages.evaluate --task stack                          # the reported run (evaluate.split: test)
    python -m stages.evaluate --task stack --split val --trials 10  # for choosing params

The protocol (docs/evaluate.md): per variant (``evaluate.variants``; left at its default
``[ours]`` it follows ``train.variants`` for the task), ``evaluate.trials`` trials on the seeds
of one split: ``val`` (task seed + seed_offset.val + i) for choosing params, ``test`` (task
seed + seed_offset.test + i) for the reported tables; both disjoint from each other and from
every simulated task's demonstrations (``EvaluateParams.trial_seeds``). Each trial builds
sim.robot_env.RobotWorld (``evaluate.camera_override`` replaces one camera), hands only its
adapters and rig to deploy.runner.Runner with the frozen export (models/<task>/frozen/<variant>/)
and the task's spec (grasp, release rule), and classifies the end with
sim.robot_env.truth_success. A variant whose policy takes no tactile input runs without the
tactile force model (the runner gives it no touch). Trials run in parallel, one
single-threaded process per core (``evaluate.workers``).

Writes metrics/evaluate/<task>.json {variant: {success, process_failure, outcome_failure
(fractions), trials, split, ci95: {success: [lo, hi], ...} (95 % Wilson intervals)}},
reports/evaluate/<task>/<variant>/trial_XX.mp4 (both cameras side by side) + trials.json
(reason per trial), and reports/evaluate/<task>.md (the table with intervals, the split, the
trial count and every failure's reason). A ``--split`` other than ``evaluate.split`` writes to
metrics/evaluate_<split>/ and reports/evaluate_<split>/ instead, so choosing params never
overwrites the reported tables. A recorded task (``tasks.<task>.source`` is a folder) has no
simulated world: its metrics file says {"skipped": "<why>"}.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import typer

from deploy.evaluation_params import SPLITS
from deploy.perception_online import ONLINE_DEPTH
from ocra_policy.config import VARIANT_TITLES
from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.stats import split_row, wilson_interval
from pipeline.tasks import TaskSpec, frozen_dir, load_tasks, metrics_path, task_section, task_spec

STAGE = "evaluate"
OUTCOMES = ("success", "process_failure", "outcome_failure")
# per step (per prediction for policy_ms); not written to trials.json
SERIES = ("step_ms", "step_cpu_ms", "perceive_ms", "policy_ms", "prediction_wait_ms", "perceive_parts_ms")


def reports_dir(task: str, folder: str = STAGE) -> Path:
    return Path("reports") / folder / task


def output_folder(split: str, params) -> str:
    """`evaluate` for the split params.yaml names (what DVC tracks), `evaluate_<split>` otherwise."""
    return STAGE if split == params.split else f"{STAGE}_{split}"


def variants_for(task: str, params) -> list[str]:
    if list(params.variants) != ["ours"]:
        return list(params.variants)
    try:
        return list(load_section("train").variants_for(task))
    except (ParamsError, AttributeError):
        return ["ours"]


def demonstration_seeds(tasks: dict[str, TaskSpec]) -> dict[str, range]:
    """Each simulated task's demonstration seeds (task seed + episode index)."""
    return {f"tasks.{name}": range(t.seed, t.seed + t.episodes) for name, t in tasks.items() if t.simulated}


def trial_seeds(task: str, params, split: str | None = None) -> list[int]:
    """The seeds of `task`'s trials on `split`, checked against every task's demonstrations."""
    tasks = load_tasks()
    if task not in tasks:
        raise ParamsError(f"params.yaml: tasks.{task} is not defined; defined: {', '.join(tasks)}")
    return params.trial_seeds(tasks[task].seed, demonstration_seeds(tasks), split)


def skip_reason(task: str, spec: TaskSpec) -> str | None:
    if spec.simulated:
        return None
    return (f"tasks.{task}.source is a folder of recordings ({spec.source}), not sim: closed-loop "
            f"evaluation needs a simulated world; run the policy on the robot (`ocra deploy run --task {task}`)")


class SimClock:
    """The simulator's time. ``real_time``: a wait also sleeps to the wall clock's next tick,
    so the loop keeps a robot's pace (deploy.clock.WallClock) instead of running as fast as the
    simulator allows; what the runner does in the background then gets what is left of each
    control period, as on hardware. The trial's result is the same either way."""

    def __init__(self, world, real_time: bool = False) -> None:
        from deploy.clock import WallClock

        self.world, self._pace = world, WallClock() if real_time else None

    def now(self) -> float:
        return self.world.now

    def wait(self, dt: float) -> None:
        self.world.advance(dt)
        if self._pace is not None:
            self._pace.wait(dt)


def sim_runner(world, task: str, policy, seed: int, deploy_params, force_model=None, spec=None,
               online_depth: str | None = None, real_time: bool = False, record_video: bool = False):
    """The deploy Runner on a simulated world's adapters, as a trial runs it (tools/grasp_check.py
    runs its grasp alone)."""
    from deploy.interfaces import make_adapter
    from deploy.runner import Runner

    rig = world.rig()
    depth = None if online_depth is None else replace(task_section("depth", task), backend=online_depth)
    robot = make_adapter("robot", "sim", deploy_params, world=world)
    gripper = make_adapter("gripper", "sim", deploy_params, world=world)
    cams = {c: make_adapter("camera", "sim", deploy_params, world=world, camera=c) for c in rig.camera_names}
    pads = {p: make_adapter("tactile", "sim", deploy_params, world=world, pad=p) for p in rig.tactile_pads}
    return Runner(policy, rig, world.scene.prompts, robot, gripper, cams, pads, deploy_params,
                  SimClock(world, real_time), force_model=force_model, seed=seed, record_video=record_video,
                  data_fps=world.cfg.fps, spec=spec or task_spec(task), depth_params=depth)


def run_trial(task: str, policy, seed: int, eval_params, deploy_params=None, sim_cfg=None,
              force_model=None, video_path: Path | None = None, spec=None, online_depth: str | None = None,
              real_time: bool = False) -> dict:
    """One closed-loop trial; returns the classification and the loop's figures. ``spec``: the
    task's TaskSpec (its grasp and release rule; default: params.yaml's tasks.<task>).
    ``online_depth``: the online perception's depth backend instead of params depth.backend.
    ``real_time``: the loop at the control rate in wall time (SimClock), for timing it."""
    from sim.robot_env import RobotWorld, truth_success

    deploy_params = deploy_params or load_section("deploy")
    world = RobotWorld(task, seed, sim_cfg, eval_params.camera_override)
    t0 = time.perf_counter()
    try:
        runner = sim_runner(world, task, policy, seed, deploy_params, force_model, spec, online_depth,
                            real_time, record_video=video_path is not None)
        res = runner.run(eval_params.max_trial_s * runner.spec.picks)  # max_trial_s is per pick
        verdict = truth_success(world, res.stop_reason, res.completed, res.released, runner.spec.picks)
        if video_path is not None and res.frames:
            from deploy.trace import trace_path
            from pipeline.video import write_video

            video_path.parent.mkdir(parents=True, exist_ok=True)
            write_video(video_path, np.stack(res.frames), fps=deploy_params.rate_hz, crf=23, pix_fmt="yuv420p")
            res.trace.save(trace_path(video_path))  # what `ocra show trial` draws beside the video
    finally:
        world.close()
    ms = np.asarray(res.step_ms) if res.step_ms else np.zeros(1)
    cpu = np.asarray(res.step_cpu_ms) if res.step_cpu_ms else np.zeros(1)
    return {"seed": seed, "outcome": verdict["outcome"], "reason": verdict["reason"],
            "stop_detail": res.stop_detail, "completed": res.completed, "released": res.released, "steps": res.steps,
            "sim_s": world.now, "wall_s": time.perf_counter() - t0, "grip_feedback": res.grip_feedback,
            "control_step_ms_p50": float(np.percentile(ms, 50)), "control_step_ms_p95": float(np.percentile(ms, 95)),
            "control_step_cpu_ms_p50": float(np.percentile(cpu, 50)),
            "control_step_cpu_ms_p95": float(np.percentile(cpu, 95)),
            "perceive_ms_p50": _p50(res.perceive_ms), "policy_ms_p50": _p50(res.policy_ms),
            "sense_ms_p50": _p50(res.sense_ms), "step_ms": list(res.step_ms), "step_cpu_ms": list(res.step_cpu_ms),
            "perceive_ms": list(res.perceive_ms), "policy_ms": list(res.policy_ms),
            "prediction_wait_ms": list(res.prediction_wait_ms), "perceive_parts_ms": dict(res.perceive_parts_ms),
            "prediction_wait_ms_p95": _p(res.prediction_wait_ms, 95), "events": res.events,
            **{k: verdict[k] for k in JUDGE_FIGURES if k in verdict}}


# The judges' own figures kept per trial: where a placed object ended; how far a pushed one went,
# and the stroke; how hard a fragile one was gripped; where the ball went on the scoop; where the
# water went. Each key is one task's, so adding one leaves the other tasks' trials unchanged.
JUDGE_FIGURES = ("placed", "block", "stroke", "grip", "lifted", "ball_off_plate", "ball_max_height_m", "pour")


def _p50(x) -> float | None:
    return _p(x, 50)


def _p(x, q) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


def summarize(trials: list[dict], split: str) -> dict:
    """Rates (fractions), the trial count, the split and each rate's 95 % Wilson interval."""
    n = len(trials)
    counts = {k: sum(t["outcome"] == k for t in trials) for k in OUTCOMES}
    out: dict = {k: counts[k] / n for k in OUTCOMES}
    out["trials"], out["split"] = n, split
    out["ci95"] = {k: [round(x, 4) for x in wilson_interval(counts[k], n)] for k in OUTCOMES}
    return out


def _rate(m: dict, key: str) -> str:
    lo, hi = m["ci95"][key]
    return f"{m[key]:.0%} ({lo:.0%}-{hi:.0%})"


def table_markdown(task: str, metrics: dict, trials: dict, camera_override=None) -> str:
    first = next(iter(trials.values()), [])
    seeds = f"seeds {first[0]['seed']}-{first[-1]['seed']}" if first else "no trials"
    split = next(iter(metrics.values()))["split"] if metrics else "?"
    lines = [f"# Closed-loop evaluation: {task}", "",
             f"Split: **{split}** ({seeds}), {len(first)} trials per variant. Each rate with its 95 % "
             "Wilson interval.", ""]
    if camera_override is not None:
        o = camera_override
        lines += [f"Camera override: {o.camera} replaced by a camera at {list(o.pos)} looking at "
                  f"{list(o.lookat)}, vertical field of view {o.fovy_deg:g} deg (a view the "
                  "demonstrations never had).", ""]
    lines += ["| Method | Success | Proc. Fail. | Out. Fail. | Trials |", "|---|---|---|---|---|"]
    for v, m in metrics.items():
        lines.append(f"| {row_title(v)} | {_rate(m, 'success')} | {_rate(m, 'process_failure')} | "
                     f"{_rate(m, 'outcome_failure')} | {m['trials']} |")
    lines += ["", "Failures:", ""]
    for v, ts in trials.items():
        for i, t in enumerate(ts):
            if t["outcome"] != "success":
                lines.append(f"- {v} trial {i:02d} (seed {t['seed']}): {t['outcome']}: {t['reason']}")
    return "\n".join(lines) + "\n"


def skipped_markdown(task: str, why: str) -> str:
    return f"# Closed-loop evaluation: {task}\n\nSkipped: {why}.\n"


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
    spec: TaskSpec


_LOADED: dict = {}  # per process: frozen policies and the force model, loaded once


def _cached(key, load):
    if key not in _LOADED:
        _LOADED[key] = load()
    return _LOADED[key]


def run_trial_job(job: TrialJob) -> dict:
    """One trial in a worker process (module-level so the process pool can pickle it)."""
    from deploy.perception_online import force_model_or_none
    from deploy.policy_files import load_frozen, takes_touch

    policy = _cached(("policy", str(job.model_dir)), lambda: load_frozen(job.model_dir))
    # a policy without tactile input gets no touch: no force model to load for it
    force_model = _cached("force_model", force_model_or_none) if takes_touch(policy) else None
    t = run_trial(job.task, policy, job.seed, job.params, job.deploy_params, job.sim_cfg, force_model,
                  job.video_path, job.spec, split_row(job.variant)[1])
    print(f"{job.task}/{job.variant} trial {job.index:02d} (seed {job.seed}): {t['outcome']} - {t['reason']} "
          f"[{t['steps']} steps, {t['wall_s']:.0f} s]", file=sys.stderr)
    return t


def run(task: str, params=None, variants: list[str] | None = None, models: Path | None = None,
        metrics_file: Path | None = None, reports: Path | None = None, sim_cfg=None, deploy_params=None,
        split: str | None = None) -> dict:
    """Every trial of every variant on `split` (default evaluate.split; in parallel:
    `evaluate.workers`), then metrics, trials.json and the table. Trials are independent and
    seeded, so the results don't depend on scheduling. A recorded task is skipped, saying why."""
    params = params or load_section(STAGE)
    split = split or params.split
    folder = output_folder(split, params)
    reports = Path(reports or reports_dir(task, folder))
    metrics_file = Path(metrics_file or metrics_path(folder, task))
    spec = task_spec(task)
    why = skip_reason(task, spec)
    if why is not None:
        return _write_skipped(task, why, metrics_file, reports)
    seeds = trial_seeds(task, params, split)
    names = variants or variants_for(task, params)
    models = Path(models or frozen_dir(task))
    for name in names:  # fail before any trial if an export is missing or a depth can't run online
        variant, online_depth = split_row(name)
        if not (models / variant).is_dir():
            raise FileNotFoundError(f"{models / variant}: no frozen policy for variant {variant!r} "
                                    "(run the export stage)")
        if online_depth is not None and online_depth not in ONLINE_DEPTH:
            raise ValueError(f"evaluate variant {name!r}: online depth {online_depth!r} is not one of "
                             f"{', '.join(ONLINE_DEPTH)}")
    from pipeline.executor import run_map
    from sim.config import load_sim_config

    # the task's own simulate params (a twin on another rig preset is evaluated on that rig)
    sim_cfg = sim_cfg or load_sim_config(overrides=spec.overrides("simulate") or None)
    deploy_params = deploy_params or load_section("deploy")
    jobs = [TrialJob(task, name, i, seed, models / split_row(name)[0], params, deploy_params, sim_cfg,
                     reports / name / f"trial_{i:02d}.mp4" if params.video else None, spec)
            for name in names for i, seed in enumerate(seeds)]
    results = run_map(run_trial_job, jobs, workers=params.workers, desc=f"evaluate {task} ({split})")
    metrics, all_trials = {}, {}
    for name in names:
        trials = [t for job, t in zip(jobs, results) if job.variant == name]
        metrics[name] = summarize(trials, split)
        all_trials[name] = trials
        (reports / name).mkdir(parents=True, exist_ok=True)
        brief = [{k: v for k, v in t.items() if k not in SERIES} for t in trials]
        (reports / name / "trials.json").write_text(json.dumps(brief, indent=2, default=_json) + "\n")
    store.write_json_metrics(metrics_file, metrics)
    _write_text(reports.parent / f"{task}.md", table_markdown(task, metrics, all_trials, params.camera_override))
    return metrics


VIEW_METRICS = Path("metrics") / "paper" / "view_generalisation.json"
VIEW_REPORTS = Path("reports") / "paper" / "view_generalisation"


def run_view_generalisation(params=None, paper=None, **kwargs) -> dict:
    """The paper's view-generalisation test (params ``paper.view_generalisation``): the task's
    variants on the evaluate split, one camera replaced. Writes metrics/paper/view_generalisation.json
    and reports/paper/view_generalisation/<task>(.md)."""

    view = (paper or load_section("paper")).view_generalisation
    params = replace(params or load_section(STAGE), camera_override=view.camera_override, variants=list(view.variants))
    kwargs.setdefault("metrics_file", VIEW_METRICS)
    kwargs.setdefault("reports", VIEW_REPORTS / view.task)
    return run(view.task, params, list(view.variants), **kwargs)


def row_title(name: str) -> str:
    variant, depth = split_row(name)
    title = VARIANT_TITLES.get(variant, variant)
    return title if depth is None else f"{title}, online depth: {depth}"


def _write_skipped(task: str, why: str, metrics_file: Path, reports: Path) -> dict:
    metrics = {"skipped": why}
    store.write_json_metrics(metrics_file, metrics)
    reports.mkdir(parents=True, exist_ok=True)  # the stage's output folder exists either way
    _write_text(reports.parent / f"{task}.md", skipped_markdown(task, why))
    return metrics


def _write_text(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(path) as tmp:
        tmp.write_text(text)


def _json(x):
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def main(task: str = typer.Option(..., help="task name from params.yaml"),
         variant: list[str] = typer.Option(None, help="evaluate only these variants"),
         trials: int = typer.Option(None, help="override evaluate.trials"),
         split: str = typer.Option(None, help="val (for choosing params) or test; default evaluate.split. "
                                              "Another split than evaluate.split writes to *evaluate_<split>/"),
         view_generalisation: bool = typer.Option(False, "--view-generalisation",
                                                  help="the paper's novel-view test (params paper.view_generalisation; "
                                                       "--task must name its task)")) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)  # the loop is sequential; extra threads only contend on 2 cores
    try:
        params = load_section(STAGE, overrides={"evaluate.trials": trials} if trials else None)
        if split is not None and split not in SPLITS:
            raise ValueError(f"--split: expected one of {', '.join(SPLITS)}, got {split!r}")
        if view_generalisation:
            view_task = load_section("paper").view_generalisation.task
            if task != view_task:
                raise ValueError(f"--view-generalisation: params paper.view_generalisation.task is {view_task!r}, "
                                 f"not --task {task!r}")
            metrics = run_view_generalisation(params, split=split)
        else:
            metrics = run(task, params, variant or None, split=split)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    if "skipped" in metrics:
        print(f"{task}: skipped: {metrics['skipped']}", file=sys.stderr)
        return
    for v, m in metrics.items():
        lo, hi = m["ci95"]["success"]
        print(f"{task}/{v} ({m['split']}): success {m['success']:.0%} (95 % CI {lo:.0%}-{hi:.0%}), process failure "
              f"{m['process_failure']:.0%}, outcome failure {m['outcome_failure']:.0%} over {m['trials']} trials",
              file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
