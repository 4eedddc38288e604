"""DVC stage `simulate` (foreach task): fill data/raw/<task>/ with the task's raw episodes.

A simulated task (`tasks.<name>.source: sim`) renders its demonstrations in its world
(sim/tasks/<world>.py, `tasks.<name>.world`, default the task's name); a recorded task
(`source: /path/to/recordings/<name>`) is validated and imported as hard links (a copy where
links can't cross file systems), so every later stage reads data/raw/<task> either way.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.tasks import raw_dir, task_spec
from pipeline.validate import validate


def simulate_task(task: str, out: Path, workers: int | None = None) -> None:
    from sim.demos import generate_task, sensor_hooks

    spec = task_spec(task)
    cfg = load_section("simulate")
    with store.atomic_path(out) as tmp:
        tmp.mkdir(parents=True)
        generate_task(task, spec.episodes, spec.seed, tmp, cfg, workers=workers, hooks=sensor_hooks(),
                      world=spec.world_name(task))
        # a worker that died mid-episode (then retried on the ray executor) left its temporary
        store.clean_stale_temporaries(tmp / task / "episodes")
        os.replace(tmp / task, tmp.with_name(tmp.name + ".task"))
        tmp.rmdir()
        os.replace(tmp.with_name(tmp.name + ".task"), tmp)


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
