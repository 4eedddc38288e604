"""`ocra bench perception`: frames/s of each perception stage and of the whole chain.

Default chain: stereo depth + classical masks + point-to-plane ICP (the issue's target: >= 10
two-view frames/s at 224x224 on 2 cores). Simulated Stack episodes are generated once into
the temp folder and reused (the simulator is imported lazily: only this benchmark needs it).
Each episode runs the whole chain in its own worker, `workers` of them at a time, the way a
stage's executor spreads episodes over cores; per-stage seconds come from inside the chain,
so process start-up is not counted, and `chain_wall_frames_per_s` says what it costs with it.

Figures (flat): <stage>_frames_per_s and chain_frames_per_s (two-view frames per second with
all workers busy), chain_wall_frames_per_s, the same from CPU seconds (<stage>_cpu_frames_per_s,
chain_cpu_frames_per_s: what the cores would give without neighbours; compare with
load_average_1min), frames, episodes, workers, and the chain's accuracy on the same episodes.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

CHAIN_OVERRIDES = {"depth.backend": "stereo", "masks.backend": "classical",
                   "trajectories.method": "icp_point_to_plane"}


def _bench_episodes(quick: bool) -> Path:
    """A task folder of simulated Stack episodes, made on first use and reused afterwards."""
    from pipeline.validate import validate

    n, seconds = (2, 2.0) if quick else (4, 4.5)
    root = Path(tempfile.gettempdir()) / "ocra-bench-perception" / f"stack-{n}x{seconds:g}s"
    task = root / "stack"
    if task.is_dir() and validate(task).ok and len(list((task / "episodes").iterdir())) == n:
        return task
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim.config import SimConfig
    from sim.demos import generate_task

    shutil.rmtree(root, ignore_errors=True)
    generate_task("stack", n, 0, root, SimConfig(duration_s=seconds), workers=min(2, n))
    return task


def _single_episode_tasks(task: Path, scratch: Path) -> list[Path]:
    """One task folder per episode (links, no copies), so each runs the chain in one worker."""
    out = []
    for ep in sorted((task / "episodes").iterdir()):
        one = scratch / ep.name / task.name
        (one / "episodes").mkdir(parents=True)
        os.symlink(task / "rig.json", one / "rig.json")
        os.symlink(ep, one / "episodes" / ep.name)
        out.append(one)
    return out


def _chain(job: tuple[str, str]) -> dict:
    """Worker: the whole chain on one single-episode task folder, with stage timings."""
    from pipeline.formats import list_episodes
    from stages.perceive import perceive

    task_dir, out_dir = Path(job[0]), Path(job[1])
    res = perceive(task_dir, out_dir, overrides=CHAIN_OVERRIDES, workers=1, params_file=os.devnull,
                   validate_input=False)
    res["frames"] = list_episodes(task_dir)[0].meta().n_frames
    return res


def bench_perception(quick: bool = False) -> dict:
    """Time stereo + classical masks + point-to-plane ICP on simulated Stack episodes."""
    from pipeline.executor import run_map
    from stages.perceive import CHAIN

    os.environ.setdefault("OCRA_QUIET", "1")
    task = _bench_episodes(quick)
    workers = min(2, os.cpu_count() or 1)
    with tempfile.TemporaryDirectory(prefix="ocra-bench-chain-") as tmp:
        tasks = _single_episode_tasks(task, Path(tmp) / "raw")
        jobs = [(str(t), str(Path(tmp) / "out" / t.parent.name)) for t in tasks]
        t0 = time.perf_counter()
        results = run_map(_chain, jobs, workers=workers, desc="perception chain")
        wall = time.perf_counter() - t0
    frames = sum(r["frames"] for r in results)
    fig: dict = {"episodes": len(results), "frames": frames, "workers": workers,
                 "width": 224, "height": 224}
    busy = {s: sum(r["timings_s"][s] for r in results) / workers for s in CHAIN}
    cpu = {s: sum(r["cpu_s"][s] for r in results) / workers for s in CHAIN}
    for s in CHAIN:
        fig[f"{s}_frames_per_s"] = frames / busy[s]
    fig["chain_frames_per_s"] = frames / sum(busy.values())
    fig["chain_wall_frames_per_s"] = frames / wall
    # the same from CPU seconds: what `workers` cores of our own would give (on a shared
    # machine wall-clock figures also measure the neighbours' load)
    for s in CHAIN:
        fig[f"{s}_cpu_frames_per_s"] = frames / cpu[s]
    fig["chain_cpu_frames_per_s"] = frames / sum(cpu.values())
    fig["load_average_1min"] = os.getloadavg()[0]
    fig["chain_target_frames_per_s"] = 10.0

    def mean(stage: str, key: str):
        vals = [r[stage].get(key) for r in results if r[stage].get(key) is not None]
        return float(sum(vals) / len(vals)) if vals else None

    for stage, key, name in (("depth", "abs_rel", "depth_abs_rel"), ("depth", "rmse_mm", "depth_rmse_mm"),
                             ("depth", "valid_fraction", "depth_valid_fraction"),
                             ("masks", "iou_manipulated", "masks_iou_manipulated"),
                             ("clouds", "chamfer_mm", "clouds_chamfer_mm"),
                             ("trajectories", "rot_err_deg_median", "rot_err_deg_median"),
                             ("trajectories", "trans_err_mm_median", "trans_err_mm_median"),
                             ("trajectories", "drift_mm_median", "drift_mm_median")):
        fig[name] = mean(stage, key)
    return fig
