"""Perception outside DVC: depth -> masks -> clouds -> trajectories on any raw task folder.

`perceive(task_dir, out_dir)` is what `ocra perceive` runs, e.g. on a user's new recording: the
same stage functions DVC runs (stages.<name>.run), with params.yaml's settings (or the
defaults where there is no params.yaml) and dotted overrides like `dvc exp run -S`, writing
the same artifacts in the same layout:

    <out>/depth/<task>/<ep>.zarr   <out>/masks/<task>/<ep>.zarr   <out>/clouds/<task>/<ep>.zarr
    <out>/trajectories/<task>/<ep>.zarr   <out>/metrics/<stage>/<task>.json
    <out>/reports/quality/<task>.md   (truth-free figures with their limits: stages/quality.py)

Metrics against truth are filled in when the episodes have truth/ (simulated), None otherwise.
(This module imports the stage modules lazily: it is the one place in pipeline/ that drives
stages, so `ocra perceive` and the benchmark share it.)
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

CHAIN = ("depth", "masks", "clouds", "trajectories")


class PerceptionError(ValueError):
    """The raw folder cannot be perceived; the message lists what is wrong with it."""


def _params_class(stage: str):
    if stage == "depth":
        from pipeline.depth.config import DepthParams as cls
    elif stage == "masks":
        from pipeline.masks.config import MaskParams as cls
    elif stage == "clouds":
        from pipeline.clouds.config import CloudsParams as cls
    elif stage == "quality":
        from pipeline.quality import QualityParams as cls
    else:
        from pipeline.registration.config import TrajectoryParams as cls
    return cls


def stage_params(stage: str, overrides: dict[str, Any] | None = None, params_file: str | Path | None = None):
    """The validated params of one chain stage: params.yaml's section (defaults when there is
    no params.yaml) with the overrides whose dotted key starts with `<stage>.` applied."""
    from pipeline.config import apply_overrides, from_dict, load_section, params_path

    mine = {k: v for k, v in (overrides or {}).items() if k.split(".", 1)[0] == stage}
    cls = _params_class(stage)  # importing it registers the section
    if params_path(params_file).is_file():
        return load_section(stage, params_file, overrides=mine or None)
    data = apply_overrides({stage: {}}, mine)[stage] if mine else {}
    return from_dict(cls, data, f"{stage} (defaults; no params.yaml)")


def _check_overrides(overrides: dict[str, Any]) -> None:
    unknown = sorted(k for k in overrides if k.split(".", 1)[0] not in CHAIN)
    if unknown:
        raise PerceptionError(f"overrides {unknown}: perception takes keys of the sections {', '.join(CHAIN)}")


def perceive(task_dir: str | Path, out_dir: str | Path, overrides: dict[str, Any] | None = None,
             workers: int | None = None, params_file: str | Path | None = None,
             validate_input: bool = True) -> dict:
    """Run the perception chain on the raw task folder `task_dir` into `out_dir`.

    Returns {stage: that stage's task metrics, "timings_s": {stage: wall seconds}, "cpu_s":
    {stage: CPU seconds of this process}}; the metrics
    are also written to <out>/metrics/<stage>/<task>.json.
    """
    import stages.clouds
    import stages.depth
    import stages.masks
    import stages.trajectories
    from pipeline import store
    from pipeline.validate import validate

    task_dir, out_dir = Path(task_dir), Path(out_dir)
    overrides = dict(overrides or {})
    _check_overrides(overrides)
    if validate_input:
        report = validate(task_dir)
        if not report.ok:
            raise PerceptionError(f"{task_dir}: not a raw task folder in ocra's format "
                                  f"({len(report.problems)} problem(s)):\n  " + "\n  ".join(report.problems))
    task = task_dir.name
    params = {s: stage_params(s, overrides, params_file) for s in CHAIN}
    dirs = {s: out_dir / s / task for s in CHAIN}
    runs = {
        "depth": lambda: stages.depth.run(task_dir, dirs["depth"], params["depth"], workers),
        "masks": lambda: stages.masks.run(task_dir, dirs["masks"], params["masks"], workers),
        "clouds": lambda: stages.clouds.run(task_dir, dirs["clouds"], params["clouds"], workers,
                                            depth_dir=dirs["depth"], masks_dir=dirs["masks"]),
        "trajectories": lambda: stages.trajectories.run(task_dir, dirs["trajectories"], params["trajectories"],
                                                        workers, clouds_dir=dirs["clouds"]),
    }
    # wall seconds, and CPU seconds of this process (what the stage costs on an idle core;
    # with workers > 1 the episodes' CPU time is in the worker processes instead)
    results: dict[str, Any] = {"timings_s": {}, "cpu_s": {}}
    for stage in CHAIN:
        t0, c0 = time.perf_counter(), time.process_time()
        metrics = runs[stage]()
        results["timings_s"][stage] = time.perf_counter() - t0
        results["cpu_s"][stage] = time.process_time() - c0
        store.write_json_metrics(out_dir / "metrics" / stage / f"{task}.json", metrics)
        results[stage] = metrics
    results["quality"] = _quality(task, task_dir, dirs, out_dir, stage_params("quality", params_file=params_file), workers)
    return results


def _quality(task: str, task_dir: Path, dirs: dict[str, Path], out_dir: Path, params, workers) -> dict:
    """The truth-free figures (what a recording is judged by), written beside the others."""
    import stages.quality
    from pipeline import store
    from pipeline.quality import report_markdown

    figures = stages.quality.run(task, task_dir, dirs["depth"], dirs["masks"], dirs["trajectories"], params, workers)
    store.write_json_metrics(out_dir / "metrics" / "quality" / f"{task}.json", figures)
    report = out_dir / "reports" / "quality" / f"{task}.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(report) as tmp:
        tmp.write_text(report_markdown(task, figures))
    return figures
