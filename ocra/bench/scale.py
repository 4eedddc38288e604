"""`ocra bench scale`: what one task's pipeline costs as its number of episodes grows (docs/scale.md).

In a temporary copy of the repository (code, params, dvc.yaml and the shared models the stages
read; its own DVC cache, never the shared one) with one simulated task, for each size in
`episodes` every stage of `stages` runs from scratch through `dvc repro --single-item`, timed
per stage (a Python process with its imports, DVC's checks, the work). After the largest size
one episode is added (simulate re-run), and the per-episode stages re-run in one `dvc repro`
call, as a user's `dvc repro` runs them; then the same call from scratch at N + 1:
`incremental_fraction` = the add's seconds / the from-scratch call's (`add_one_call`,
`from_scratch_call`, each with its stages' shares from DVC's "Running stage" lines). Each
stage gets a least-squares line
seconds = intercept + slope * episodes, its R^2, and the log-log slope between the two largest
sizes (1 = linear; more = worse than linear).

    ocra bench scale --json F --arg episodes=[6,12,24,48] --arg duration=4.5 --arg train_steps=100
    # or one size per run (add_one=false but the largest), joined by ocra.bench.scale.merge

Returns {episodes: [...], stage_seconds: {stage: [...]}, incremental_fraction, fits: {stage:
{...}}, add_one_seconds: {stage: s}, ...}. The building blocks (clone_repo, set_task_size,
repro_stage) are also .ci/incremental_episodes.py's.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
COPY = ["pyproject.toml", "params.yaml", "dvc.yaml", ".dvcignore", ".gitignore",
        "pipeline", "stages", "sim", "ocra", "ocra_train", "ocra_policy", "deploy"]
# shared models the per-task stages read (DVC outputs of the shared stages): copied when present
MODELS = {"tactile_forces": "models/tactile_force", "train": "models/tactile_encoder"}
PER_EPISODE = ["depth", "masks", "clouds", "trajectories", "tactile_flow", "tactile_forces"]
ALL_STAGES = ["simulate", *PER_EPISODE, "dataset", "train"]
QUICK_STAGES = ["simulate", "depth", "masks", "clouds", "trajectories", "tactile_flow"]  # no shared models
TASK = "stack"
DVC = str(Path(sys.executable).with_name("dvc"))


def _env() -> dict[str, str]:
    """The stages' environment: this interpreter's bin first, progress bars quiet."""
    return dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", OCRA_QUIET="1")


def _remove_output(repo: Path, stage: str, task: str) -> None:
    out = stage_out(repo, stage, task)
    if out.exists():
        shutil.rmtree(out) if out.is_dir() else out.unlink()


def run_cmd(cmd: list[str], cwd: Path) -> None:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=_env())
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed in {cwd}:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}")


def copy_code(dest: Path) -> None:
    """The repository's code, params and dvc.yaml (COPY) into `dest`, without caches."""
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "tmp", "cache"))
        elif src.exists():
            shutil.copy2(src, dest / name)


def clone_repo(dest: Path, episodes: int, duration: float, stages: list[str] = ALL_STAGES,
               train_steps: int = 100, task: str = TASK) -> None:
    """The repository's code and params in `dest` (a git + DVC repo of its own), the task at
    `episodes` episodes of `duration` s, and the shared models that `stages` read."""
    copy_code(dest)
    (dest / ".dvc").mkdir()  # config only: config.local may point at a shared cache
    shutil.copy2(ROOT / ".dvc" / "config", dest / ".dvc" / "config")
    for stage, model in MODELS.items():
        if stage in stages:
            if not (ROOT / model).is_dir():
                raise SystemExit(f"{ROOT / model}: missing; the {stage} stage reads it "
                                 f"(`dvc checkout {model}` or `dvc repro {Path(model).name}`)")
            shutil.copytree(ROOT / model, dest / model)
    set_task_size(dest, episodes, duration, train_steps, task)
    git = ["git", "-c", "user.email=ci@ocra", "-c", "user.name=ci"]
    for cmd in (["git", "init", "-q"], git + ["add", "-A"], git + ["commit", "-qm", "clone"]):
        run_cmd(cmd, dest)


def set_task_size(repo: Path, episodes: int, duration: float, train_steps: int = 100, task: str = TASK) -> None:
    """params.yaml: only `task`, at `episodes` of `duration` s; train runs `train_steps` steps of Ours."""
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["tasks"] = {task: {**params["tasks"][task], "episodes": episodes}}
    params["simulate"]["duration_s"] = {task: duration}
    params["train"].update(steps=train_steps, variants={**params["train"]["variants"], task: ["ours"]})
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def stage_out(repo: Path, stage: str, task: str = TASK) -> Path:
    if stage == "simulate":
        return repo / "data" / "raw" / task
    if stage == "dataset":
        return repo / "data" / "dataset" / f"{task}.zarr"
    if stage == "train":
        return repo / "models" / task / "train"
    return repo / "data" / stage / task


def repro_stage(repo: Path, stage: str, from_scratch: bool = False, task: str = TASK) -> float:
    """Seconds of `dvc repro --single-item stage@task`; from scratch deletes its output first
    (--force alone keeps a persistent output, and its episodes would be found fresh)."""
    t0 = time.perf_counter()
    if from_scratch:
        _remove_output(repo, stage, task)
    run_cmd([DVC, "repro", "--single-item", *(["--force"] * from_scratch), f"{stage}@{task}"], repo)
    return round(time.perf_counter() - t0, 2)


def repro_stages(repo: Path, stages: list[str], from_scratch: bool = False, task: str = TASK) -> dict:
    """One `dvc repro --single-item` of `stages` in order, one DVC process as a user's `dvc repro`
    is: {"seconds": the call, "stage_seconds": {stage: from DVC's "Running stage" line to the next
    one's}, "dvc_start_s": before the first}. From scratch deletes their outputs first."""
    if from_scratch:
        for stage in stages:
            _remove_output(repo, stage, task)
    cmd = [DVC, "repro", "--single-item", *(["--force"] * from_scratch), *(f"{s}@{task}" for s in stages)]
    t0 = time.perf_counter()
    marks, lines = [], []
    with subprocess.Popen(cmd, cwd=repo, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          env=_env()) as proc:
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("Running stage '") or (line.startswith("Stage '") and "skipping" in line):
                marks.append((line.split("'")[1].split("@")[0], time.perf_counter()))
    end = time.perf_counter()
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed in {repo}:\n{''.join(lines[-60:])}")
    bounds = [t for _, t in marks] + [end]
    return {"seconds": round(end - t0, 2), "dvc_start_s": round((bounds[0] if marks else end) - t0, 2),
            "stage_seconds": {name: round(bounds[i + 1] - t, 2) for i, (name, t) in enumerate(marks)}}


def episodes_rewritten(repo: Path, stage: str, since: float, task: str = TASK) -> int:
    folder = stage_out(repo, stage, task)
    return sum(1 for p in folder.iterdir() if not p.name.startswith(".") and p.stat().st_mtime > since)


def linear_fit(x: list[float], y: list[float]) -> dict:
    """Least squares y = intercept + slope x, its R^2, and the log-log slope of the last two points."""
    n = len(x)
    mx, my = sum(x) / n, sum(y) / n
    sxx = sum((a - mx) ** 2 for a in x)
    slope = sum((a - mx) * (b - my) for a, b in zip(x, y)) / sxx if sxx else 0.0
    intercept = my - slope * mx
    ss_tot = sum((b - my) ** 2 for b in y)
    ss_res = sum((b - intercept - slope * a) ** 2 for a, b in zip(x, y))
    growth = (math.log(y[-1] / y[-2]) / math.log(x[-1] / x[-2])
              if n >= 2 and min(y[-2:]) > 0 and x[-1] != x[-2] else None)
    return {"intercept_s": round(intercept, 3), "per_episode_s": round(slope, 4),
            "r2": round(1 - ss_res / ss_tot, 4) if ss_tot else None,
            "loglog_slope_last": None if growth is None else round(growth, 3)}


def cost_curve(episodes: list[int], duration: float, stages: list[str], train_steps: int,
               task: str = TASK, add_one: bool = True) -> dict:
    """Per-stage seconds at each size from scratch, then (add_one) one episode added to the largest."""
    sizes = sorted(episodes)
    per_episode = [s for s in stages if s in PER_EPISODE]
    seconds: dict[str, list[float]] = {s: [] for s in stages}
    load: list[float] = []
    with tempfile.TemporaryDirectory(prefix="ocra-scale-") as tmp:
        repo = Path(tmp)
        clone_repo(repo, sizes[0], duration, stages, train_steps, task)
        for n in sizes:
            set_task_size(repo, n, duration, train_steps, task)
            for stage in stages:
                seconds[stage].append(repro_stage(repo, stage, from_scratch=True, task=task))
            load.append(round(os.getloadavg()[0], 2))
        added, rewritten, calls = {}, {}, {}
        if add_one:
            set_task_size(repo, sizes[-1] + 1, duration, train_steps, task)
            if "simulate" in stages:
                added["simulate"] = repro_stage(repo, "simulate", task=task)
            since = time.time()
            # the add as a user makes it: one `dvc repro` for every per-episode stage; then the
            # same call from scratch at the new size, the fraction's denominator
            add_call = repro_stages(repo, per_episode, task=task)
            rewritten = {s: episodes_rewritten(repo, s, since, task) for s in per_episode}
            scratch_call = repro_stages(repo, per_episode, from_scratch=True, task=task)
            added.update(add_call["stage_seconds"])
            calls = {"add_one_call": add_call, "from_scratch_call": scratch_call}
    return summarise({"task": task, "duration_s": duration, "train_steps": train_steps, "episodes": sizes,
                      "stage_seconds": seconds, "add_one_seconds": added, "episodes_rewritten_by_add": rewritten,
                      **calls, "load_average_1min": load})


def summarise(curve: dict) -> dict:
    """`curve` with each stage's fit (two or more sizes) and incremental_fraction (after an add):
    the one-call add over the one-call run from scratch at N + 1 where they were measured, else
    (older curves) the per-stage adds over the per-stage runs at N."""
    sizes, seconds, added = curve["episodes"], curve["stage_seconds"], curve["add_one_seconds"]
    per_episode = [s for s in seconds if s in PER_EPISODE]
    full = sum(seconds[s][-1] for s in per_episode)
    if curve.get("add_one_call") and curve.get("from_scratch_call"):
        fraction = round(curve["add_one_call"]["seconds"] / curve["from_scratch_call"]["seconds"], 3)
    else:
        fraction = round(sum(added[s] for s in per_episode) / full, 3) if added and full else None
    return {**curve, "fits": {s: linear_fit(sizes, v) for s, v in seconds.items()} if len(sizes) > 1 else {},
            "incremental_fraction": fraction}


def merge(parts: list[dict]) -> dict:
    """One curve from runs at different sizes (each run holds the machine for less time);
    the add-one figures come from the run with the largest size."""
    rows = sorted((n, part, i) for part in parts for i, n in enumerate(part["episodes"]))
    largest = max(parts, key=lambda p: max(p["episodes"]))
    stages = list(largest["stage_seconds"])
    keep = ("task", "duration_s", "train_steps", "add_one_seconds", "episodes_rewritten_by_add",
            "add_one_call", "from_scratch_call")
    return summarise({**{k: largest[k] for k in keep if k in largest},
                      "episodes": [n for n, _, _ in rows],
                      "stage_seconds": {s: [p["stage_seconds"][s][i] for _, p, i in rows] for s in stages},
                      "load_average_1min": [p["load_average_1min"][i] for _, p, i in rows]})


def bench_scale(quick: bool = False, episodes: list[int] | None = None, duration: float | None = None,
                train_steps: int | None = None, stages: list[str] | None = None, add_one: bool = True) -> dict:
    """The cost curve; --quick: 1 and 2 episodes of 2 s through the stages that need no shared model."""
    if quick:
        episodes, duration, stages = episodes or [1, 2], duration or 2.0, stages or QUICK_STAGES
    episodes, stages = episodes or [6, 12, 24, 48], stages or ALL_STAGES
    unknown = [s for s in stages if s not in ALL_STAGES]
    if unknown or not episodes or min(episodes) < 1:
        raise ValueError(f"bench scale: stages from {ALL_STAGES} (got unknown {unknown}), "
                         f"and sizes >= 1 (got {episodes})")
    return cost_curve(list(episodes), duration or 4.5, list(stages), 100 if train_steps is None else train_steps,
                      add_one=add_one)


def plot_curve(curve: dict, path: Path) -> Path:
    """Seconds per stage against episodes (points measured, lines the linear fits), log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline import store

    sizes = curve["episodes"]
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    grid = [sizes[0] * (sizes[-1] / sizes[0]) ** (i / 50) for i in range(51)]
    for i, (stage, secs) in enumerate(curve["stage_seconds"].items()):
        fit = curve["fits"].get(stage)
        ax.plot(sizes, secs, "o", color=f"C{i % 10}", label=stage)
        if fit:
            ax.plot(grid, [fit["intercept_s"] + fit["per_episode_s"] * n for n in grid], "-", color=f"C{i % 10}", lw=1)
    ax.set(xscale="log", yscale="log", xlabel="episodes", ylabel="seconds (dvc repro of the stage)",
           title=f"{curve['task']}: cost per stage ({curve['duration_s']} s episodes); lines: linear fits")
    ax.set_xticks(sizes, [str(n) for n in sizes])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
