"""`ocra train`: train policy variants and export them, outside DVC (same code as the stages)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Train diffusion-policy variants and freeze them for deployment.", no_args_is_help=True)


def _overrides(pairs: list[str]) -> dict[str, dict]:
    """`policy.rgb_width=16` -> {"policy": {"policy.rgb_width": 16}}; values parse as YAML."""
    import yaml

    by_section: dict[str, dict] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        section = key.split(".", 1)[0]
        if not sep or "." not in key or section not in ("policy", "train"):
            raise typer.BadParameter(f"'{pair}': give KEY=VALUE with KEY under policy. or train., "
                                     "e.g. policy.rgb_width=16", param_hint="--set")
        by_section.setdefault(section, {})[key] = yaml.safe_load(value)
    return by_section


@app.command("run")
def run(
    task: str = typer.Argument(..., help="task name from params.yaml"),
    variant: list[str] = typer.Option(None, help="variants to train (default: train.variants for the task)"),
    set_: list[str] = typer.Option(None, "--set", help="override a policy.* or train.* param for this run, "
                                   "like `dvc exp run -S` (repeatable; needs --out)"),
    out: Path = typer.Option(None, help="write the runs, metrics/train.json and the loss plots under this "
                             "folder instead of the pipeline's outputs"),
) -> None:
    """Train (or resume) the task's variants on data/dataset/<task>.zarr and print held-out errors.

    With --set and --out it is a side experiment (a width or step sweep, say) that leaves the
    DVC outputs alone: `ocra train run stack --variant dp_rgb --set policy.rgb_width=16
    --out runs/dp_rgb_w16`.
    """
    from pipeline.config import ParamsError, load_section
    from pipeline.tasks import dataset_path, metrics_path
    from stages import train as stage

    overrides = _overrides(set_ or [])
    if overrides and out is None:
        raise typer.BadParameter("--set changes the params the DVC outputs were made with: give --out "
                                 "so the pipeline's models/ and metrics/ stay as dvc.lock says", param_hint="--out")
    try:
        policy, train = (load_section(name, overrides=overrides.get(name)) for name in ("policy", "train"))
        if out is None:
            dirs = stage.train_dir(task), metrics_path("train", task), stage.plots_dir(task)
        else:
            dirs = out / "models", out / "metrics" / "train.json", out / "plots"
        results = stage.run(task, dataset_path(task), *dirs, policy=policy, train=train, variants=variant or None)
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    table = Table(title=f"{task}: held-out action error" + (f" ({', '.join(set_)})" if set_ else ""))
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
