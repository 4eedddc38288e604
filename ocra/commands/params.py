"""`ocra params check`: validate params.yaml against every stage's schema."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

app = typer.Typer(help="Inspect and validate params.yaml.", no_args_is_help=True)


@app.command("check")
def check(path: Path = typer.Option(Path("params.yaml"), "--params", help="params file")) -> None:
    """Validate every section of params.yaml; exit 2 with the offending key when invalid."""
    from pipeline.config import ParamsError, validate_all

    try:
        sections = validate_all(path)
        _check_task_worlds(path)
    except (ParamsError, ValueError) as e:
        Console(stderr=True).print(f"[red]error[/] {e}", soft_wrap=True, highlight=False)
        raise typer.Exit(2) from None
    Console().print(f"[green]{path}: valid[/] (sections: {', '.join(sections)})")


def _check_task_worlds(path: Path) -> None:
    """Each simulated task's world exists and its spec's prompts are the world's."""
    from pipeline.tasks import load_tasks
    from sim.tasks import world_for

    for task, spec in load_tasks(path).items():
        if spec.simulated:
            world_for(task, path)


@app.command("defaults")
def defaults(section: str = typer.Argument(None, help="one section (default: all)")) -> None:
    """Print every section's defaults as YAML (a starting point for params.yaml)."""
    import dataclasses

    import yaml

    from pipeline.config import _import_sections, registered_sections

    _import_sections()
    out = {}
    for name, tp in registered_sections().items():
        if section and name != section:
            continue
        if dataclasses.is_dataclass(tp):
            out[name] = json_ready(dataclasses.asdict(tp()))
    typer.echo(yaml.safe_dump(out, sort_keys=False, default_flow_style=None, width=100))


def json_ready(value):
    """Tuples become lists so the YAML reads like params.yaml."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value
