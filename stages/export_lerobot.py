"""DVC stage `export_lerobot` (foreach task): the task's dataset as a LeRobot v3.0 dataset.

    python -m stages.export_lerobot --task stack

Reads data/dataset/<task>.zarr, data/tactile_forces/<task> (each frame's grip force) and
data/raw/<task> (episode prompts -> task strings). Artifact data/lerobot/<task>/ in LeRobot's
v3.0 layout (features in ocra_train/lerobot_export.py, files in pipeline/lerobot.py), written
in a temporary folder and renamed. Metrics metrics/export/<task>.json: episodes, frames,
bytes (the export's size on disk), seconds (wall-clock of the export).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.formats import FormatError
from pipeline.tasks import metrics_path, raw_dir, stage_dir

STAGE = "export_lerobot"
METRICS_STAGE = "export"


def lerobot_dir(task: str) -> Path:
    return Path("data") / "lerobot" / task


def folder_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in Path(path).rglob("*") if p.is_file())


def run(raw: Path, dataset: Path, tactile_forces: Path | None, out: Path, params=None) -> dict:
    """Export one task; returns the metrics {episodes, frames, bytes, seconds}."""
    from ocra_train.lerobot_export import export_lerobot

    params = params if params is not None else load_section(STAGE)
    store.clean_stale_temporaries(Path(out).parent)
    t0 = time.perf_counter()
    summary = export_lerobot(Path(raw), Path(dataset), tactile_forces, Path(out), params)
    seconds = time.perf_counter() - t0
    return {**summary, "bytes": folder_bytes(out), "seconds": round(seconds, 2)}


def main(task: str = typer.Option(..., help="task name from params.yaml")) -> None:
    from pipeline.tasks import dataset_path

    try:
        metrics = run(raw_dir(task), dataset_path(task), stage_dir("tactile_forces", task), lerobot_dir(task))
    except (ParamsError, FormatError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(metrics_path(METRICS_STAGE, task), metrics)
    print(f"{lerobot_dir(task)}: {metrics['episodes']} episodes, {metrics['frames']} frames, "
          f"{metrics['bytes'] / 2**20:.1f} MB in {metrics['seconds']:.1f} s", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
