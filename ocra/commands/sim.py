"""`ocra sim ...`: the simulator from the command line (registered by ocra/cli.py as `sim`)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import typer

app = typer.Typer(
    help="Simulated demonstrations: MuJoCo scenes with a scripted human demonstrator, written "
         "in the raw episode format (videos, sensor depth, ground truth).",
    no_args_is_help=True,
)


def _config(params: Path | None):
    from sim.config import SimConfig, load_sim_config

    if params is not None and not params.is_file():
        raise typer.BadParameter(f"{params}: no such params file", param_hint="--params")
    path = params if params is not None else Path(os.environ.get("OCRA_PARAMS", "params.yaml"))
    return (load_sim_config(path) if path.is_file() else SimConfig()), (path if path.is_file() else None)


@app.command()
def demos(
    task: str = typer.Option(..., "--task", "-t", help="Task to simulate: a world in sim/tasks (stack, "
                             "weight_sort, ...) or a task of params.yaml (its tasks.<task>.world)."),
    episodes: int = typer.Option(10, "--episodes", "-n", min=1, help="Number of episodes."),
    seed: int = typer.Option(0, "--seed", "-s", help="Seed of episode 0; episode i uses seed + i."),
    out: Path = typer.Option(Path("data/raw"), "--out", "-o", help="Output root: writes OUT/<task>/."),
    workers: int | None = typer.Option(None, "--workers", "-w", min=1,
                                       help="Worker processes (default: one per core)."),
    params: Path | None = typer.Option(None, "--params", "-p",
                                       help="params.yaml with a `simulate` section "
                                            "(default: ./params.yaml if present, else defaults)."),
) -> None:
    """Generate N demonstrations of TASK into OUT/<task>/ (rig.json + episodes/<id>/)."""
    from rich.console import Console
    from rich.table import Table

    from pipeline.config import ParamsError
    from sim.tasks import world_for

    console = Console()
    try:
        cfg, used = _config(params)
        world = world_for(task, used)
    except ParamsError as e:
        console.print(f"[red]error:[/red] {e}")
        raise typer.Exit(2) from None
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--task") from None
    from sim.demos import generate_task, sensor_hooks

    console.print(f"[bold]simulating[/bold] {episodes} x {task} (seed {seed}..{seed + episodes - 1}) "
                  f"-> {out / task}  [dim]params: {used or 'defaults'}, "
                  f"{cfg.fps} fps, {cfg.duration_for(task, world.duration_s):g} s, {cfg.width}x{cfg.height}, "
                  f"cameras {', '.join(cfg.cameras)}[/dim]")
    t0 = time.perf_counter()
    results = generate_task(task, episodes, seed=seed, out_root=out, cfg=cfg, workers=workers,
                            hooks=sensor_hooks(used), world=world.name)
    wall = time.perf_counter() - t0

    table = Table(title=f"{task}: {out / task}", show_lines=False)
    table.add_column("episode")
    table.add_column("seed", justify="right")
    table.add_column("frames", justify="right")
    extra_keys = sorted({k for r in results for k in r["extra"]})  # the world's, e.g. the weight class
    for k in extra_keys:
        table.add_column(k)
    table.add_column("result")
    table.add_column("s", justify="right")
    for r in results:
        row = [r["episode"], str(r["seed"]), str(r["n_frames"])]
        row += [str(r["extra"].get(k, "")) for k in extra_keys]
        row += ["[green]on target[/green]" if r["success"] else "[red]missed[/red]", f"{r['seconds']:.1f}"]
        table.add_row(*row)
    console.print(table)
    ok = sum(r["success"] for r in results)
    colour = "green" if ok == len(results) else "yellow"
    console.print(f"[{colour}]{ok}/{len(results)} demonstrations ended on target[/{colour}] "
                  f"in {wall:.1f} s ({wall / len(results):.1f} s per episode wall-clock)")


@app.command()
def bench(frames: int = typer.Option(200, "--frames", min=1, help="Frame sets to render.")) -> None:
    """Measure rendering and physics throughput (two cameras, RGB + depth + segmentation)."""
    from rich.console import Console

    from ocra.bench.sim import bench_sim

    r = bench_sim(frames)
    Console().print(
        f"[bold]{r['frames_per_s']:.1f}[/bold] frame sets/s ({r['render_ms_per_frame_pair']:.1f} ms per "
        f"{r['cameras']}-camera set, {r['width']}x{r['height']}, fast={r['fast_render']}); "
        f"physics {r['physics_steps_per_s']:.0f} steps/s; episode loop {r['episode_frames_per_s']:.1f} frames/s "
        f"[dim]({r['cpu_count']} CPUs, load {r['load_average_1min']:.1f}, "
        f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')})[/dim]")
