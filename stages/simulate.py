"""DVC stage `simulate` (foreach task): fill data/raw/<task>/ with the task's raw episodes.

A simulated task (`tasks.<name>.source: sim`) renders its demonstrations in its world
(sim/tasks/<world>.py, `tasks.<name>.world`, default the task's name); a recorded task
(`source: /path/to/recordings/<name>`) is validated and imported as hard links (a copy where
links can't cross file systems), so every later stage reads data/raw/<task> either way.

Adding episodes simulates only the new ones. Episode i is seed + i whatever the task's size, so
an episode made by the same simulation (the stage's code, the simulate and tactile_sensor
params, the task's entry but its episode count: `simulation_key`) is kept. The record beside
the folder, `data/raw/.<task>.ocra-sim.json`, holds that key and each episode's content hash
when it was written (through a store.HashMemo beside it, so an untouched episode is not read
again); an episode whose content still has its hash is hard-linked into the new folder, the
same files with the same inodes, so DVC's state database and every stage's hash memo see it
unchanged. Anything else (a new key, a changed or missing episode, no record) is simulated
again. DVC keeps the folder across runs (`persist: true`); the new folder still replaces it
atomically.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.formats import episode_id
from pipeline.tasks import raw_dir, task_section, task_spec
from pipeline.validate import validate
from stages.common import code_fingerprint, hash_memo_path


def simulation_key(task: str) -> str:
    """What makes a simulated episode: the stage's code, its params, the task but its size."""
    from dataclasses import asdict

    spec = asdict(task_spec(task))
    spec.pop("episodes")
    # perception's, the labels' and the robot's, not the simulation's: the scene, the demonstrator
    # and what the cameras and pads record come from the world, the seed and the two sections
    # (every rig camera is recorded; `cameras` only picks those perception reads)
    for robot_side in ("params", "heading_period_deg", "rotation", "grasp", "release", "cameras", "picks"):
        spec.pop(robot_side)
    simulate = asdict(task_section("simulate", task))
    if isinstance(simulate["duration_s"], dict):  # this task's length only: another's leaves it be
        simulate["duration_s"] = {k: v for k, v in simulate["duration_s"].items() if k == task}
    return store.hash_params({"code": code_fingerprint("simulate"), "task": task, "spec": spec,
                              "simulate": simulate,
                              "tactile_sensor": asdict(load_section("tactile_sensor"))})


def sim_record_path(out: Path) -> Path:
    return out.parent / f".{out.name}.ocra-sim.json"


def reusable_episodes(out: Path, key: str, n_episodes: int, memo: store.HashMemo) -> list[int]:
    """Indices < n_episodes whose folder this simulation made, with the contents it made."""
    try:
        record = json.loads(sim_record_path(out).read_text())
    except (OSError, ValueError):
        return []
    if record.get("key") != key:
        return []
    made = record.get("episodes", {})
    return [i for i in range(n_episodes) if (d := out / "episodes" / episode_id(i)).is_dir()
            and made.get(d.name) == memo.hash(d)]


def _write_record(out: Path, record: dict) -> None:
    with store.atomic_path(sim_record_path(out)) as tmp:
        tmp.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def simulate_task(task: str, out: Path, workers: int | None = None) -> None:
    from sim.demos import generate_task, sensor_hooks

    spec = task_spec(task)
    cfg = task_section("simulate", task)
    key, memo = simulation_key(task), store.HashMemo(hash_memo_path(out))
    keep = reusable_episodes(out, key, spec.episodes, memo)
    _write_record(out, {"key": None})  # until the new folder is complete, nothing is reusable
    print(f"simulate {task}: {spec.episodes - len(keep)} episode(s) to simulate, {len(keep)} kept", file=sys.stderr)
    with store.atomic_path(out) as tmp:
        episodes = tmp / task / "episodes"
        episodes.mkdir(parents=True)
        for i in keep:  # hard links: the same files, inodes and mtimes
            shutil.copytree(out / "episodes" / episode_id(i), episodes / episode_id(i), copy_function=os.link)
        generate_task(task, spec.episodes, spec.seed, tmp, cfg, workers=workers, hooks=sensor_hooks(),
                      world=spec.world_name(task), keep=keep)
        # a worker that died mid-episode (then retried on the ray executor) left its temporary
        store.clean_stale_temporaries(episodes)
        os.replace(tmp / task, tmp.with_name(tmp.name + ".task"))
        tmp.rmdir()
        os.replace(tmp.with_name(tmp.name + ".task"), tmp)
    made = {episode_id(i): memo.hash(out / "episodes" / episode_id(i)) for i in range(spec.episodes)}
    memo.save()
    _write_record(out, {"key": key, "episodes": made})


def import_recorded(source: Path, out: Path) -> None:
    report = validate(source)
    if not report.ok:
        raise SystemExit(
            f"{source}: the recording is not in the raw format ({len(report.problems)} problem(s)):\n  "
            + "\n  ".join(report.problems)
            + "\nrun `ocra validate " + str(source) + "` after fixing them"
        )

    def link_or_copy(src: str, dst: str) -> None:
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy2(src, dst)

    with store.atomic_path(out) as tmp:
        shutil.copytree(source, tmp, copy_function=link_or_copy)


def main(task: str = typer.Option(..., help="task name from params.yaml"), workers: int = typer.Option(None)) -> None:
    try:
        spec = task_spec(task)
    except ParamsError as e:
        raise SystemExit(f"error: {e}") from None
    out = raw_dir(task)
    if spec.simulated:
        simulate_task(task, out, workers)
    else:
        import_recorded(Path(spec.source).expanduser(), out)
    report = validate(out)
    if not report.ok:
        raise SystemExit("simulate produced invalid episodes:\n  " + "\n  ".join(report.problems))
    print(f"{out}: {report.checked_episodes} valid episode(s)", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
