"""`ocra perceive TASK_DIR --out DIR`: the perception chain on any raw task folder, outside DVC.

depth -> masks -> clouds -> trajectories with params.yaml's settings (defaults where there is
none), the backend flags overriding them; writes the same artifacts DVC would, under DIR.
"""

from __future__ import annotations

from pathlib import Path

import typer

COMMAND_NAME = "perceive"


def command(
    task_dir: Path = typer.Argument(..., help="A raw task folder (rig.json + episodes/<id>/)."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder: DIR/<stage>/<task>/, DIR/metrics/."),
    depth_backend: str | None = typer.Option(None, "--depth-backend", help="truth | sensor | stereo | vggt"),
    masks_backend: str | None = typer.Option(None, "--masks-backend", help="truth | classical | grounded_sam2"),
    trajectories_method: str | None = typer.Option(
        None, "--trajectories-method", help="icp_point_to_plane | icp_point_to_point | kiss_icp"),
    workers: int | None = typer.Option(None, "--workers", "-w", min=1, help="Episodes in parallel (default: one per core)."),
    params: Path | None = typer.Option(None, "--params", "-p", help="params.yaml to read (default: ./params.yaml if present)."),
) -> None:
    """Run depth -> masks -> clouds -> trajectories on TASK_DIR and print the metrics."""
    from rich.console import Console
    from rich.table import Table

    from stages.perceive import CHAIN, perceive

    console = Console()
    overrides = {k: v for k, v in (("depth.backend", depth_backend), ("masks.backend", masks_backend),
                                   ("trajectories.method", trajectories_method)) if v is not None}
    try:
        results = perceive(task_dir, out, overrides=overrides, workers=workers, params_file=params)
    except (ValueError, FileNotFoundError) as e:  # every stage error is a ValueError naming episode/view
        console.print(f"[red]error:[/red] {e}", soft_wrap=True, highlight=False)
        raise typer.Exit(2) from None
    table = Table(title=f"ocra perceive {task_dir} -> {out}")
    for col in ("stage", "figure", "value"):
        table.add_column(col)
    for stage in CHAIN:
        for k, v in results[stage].items():
            if isinstance(v, (dict, list)):
                continue
            shown = "skipped (no truth)" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
            table.add_row(stage, k, shown)
        table.add_row(stage, "seconds", f"{results['timings_s'][stage]:.1f}")
    for c in results["quality"]["checks"]:
        mark = {True: "[green]ok[/green]", False: "[red]off[/red]", None: "-"}[c["ok"]]
        table.add_row("quality", c["figure"], "-" if c["value"] is None else f"{c['value']:.3g} ({c['limit']}) {mark}")
    console.print(table)
    for c in results["quality"]["checks"]:
        if c["hint"]:
            console.print(f"[yellow]{c['figure']}[/yellow]: {c['hint']} (episodes {', '.join(c['episodes_off'])})",
                          soft_wrap=True, highlight=False)
    console.print(f"[green]artifacts[/green] {out}/<stage>/{task_dir.name}/, metrics {out}/metrics/, "
                  f"quality {out}/reports/quality/{task_dir.name}.md")
