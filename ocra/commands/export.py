"""`ocra export lerobot TASK_DIR --out DIR`: a task's dataset as a LeRobot v3.0 dataset.

TASK_DIR is the raw task folder (rig.json + episodes/); the dataset and tactile-force
artifacts are looked up under --data (default `data/`, where DVC puts them):
DATA/dataset/<task>.zarr and DATA/tactile_forces/<task>/. What the export holds: docs/lerobot.md.
"""

from __future__ import annotations

from pathlib import Path

import typer

app = typer.Typer(help="Export a task's data for other tools (LeRobot).", no_args_is_help=True)


@app.command("lerobot")
def lerobot(
    task_dir: Path = typer.Argument(..., help="The raw task folder (rig.json + episodes/<id>/)."),
    out: Path = typer.Option(..., "--out", "-o", help="The LeRobot dataset folder to write (replaced if it exists)."),
    data: Path = typer.Option(Path("data"), "--data", help="Artifacts root: DATA/dataset/<task>.zarr, DATA/tactile_forces/<task>/."),
    params: Path | None = typer.Option(None, "--params", "-p", help="params.yaml to read (default: ./params.yaml if present)."),
) -> None:
    """Write the task's dataset (images, object pose + grip force, cloud, force fields, actions) for LeRobot."""
    from rich.console import Console

    from pipeline.config import ParamsError, load_section, params_path
    from stages.export_lerobot import run

    console = Console()
    task = task_dir.name
    dataset, forces = data / "dataset" / f"{task}.zarr", data / "tactile_forces" / task
    try:
        p = load_section("export_lerobot", params) if params_path(params).is_file() else None  # defaults
        metrics = run(task_dir, dataset, forces, out, p)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        console.print(f"[red]error:[/red] {e}", soft_wrap=True, highlight=False)
        raise typer.Exit(2) from None
    console.print(f"[green]wrote[/green] {out}: {metrics['episodes']} episodes, {metrics['frames']} frames, "
                  f"{metrics['bytes'] / 2**20:.1f} MB in {metrics['seconds']:.1f} s")
    console.print(f"load it: LeRobotDataset('ocra/{task}', root='{out}')")
