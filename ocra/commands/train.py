"""`ocra train`: train policy variants and export them, outside DVC (same code as the stages)."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Train diffusion-policy variants and freeze them for deployment.", no_args_is_help=True)


@app.command("run")
def run(
    task: str = typer.Argument(..., help="task name from params.yaml"),
    variant: list[str] = typer.Option(None, help="variants to train (default: train.variants for the task)"),
) -> None:
    """Train (or resume) the task's variants on data/dataset/<task>.zarr and print held-out errors."""
    from pipeline.tasks import metrics_path
    from stages import train as stage
    from pipeline.tasks import dataset_path

    results = stage.run(task, dataset_path(task), stage.train_dir(task), metrics_path("train", task),
                        stage.plots_dir(task), variants=variant or None)
    table = Table(title=f"{task}: held-out action error")
    for col in ("variant", "trans mm", "rot deg", "force N", "train s"):
        table.add_column(col, justify="right")
    for name, m in results.items():
        cells = [m.get(k) for k in stage.METRIC_KEYS]
        table.add_row(name, *("-" if v is None else f"{v:.3g}" for v in cells))
    Console().print(table)


@app.command("export")
def export(task: str = typer.Argument(..., help="task name from params.yaml")) -> None:
    """Freeze the task's trained variants into models/<task>/frozen/<variant>/."""
    from stages import export as stage
    from pipeline.tasks import train_dir

    for p in stage.run(task, train_dir(task), stage.frozen_dir(task)):
        Console().print(f"exported {p}")
