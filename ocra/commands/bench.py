"""`ocra bench NAME [--json FILE]`: measure a performance target and print its figures.

Each benchmark is a function returning a flat dict of numbers; it is looked up lazily so a
benchmark's heavy imports cost nothing until it runs. The benchmarks live in ocra/bench/, one module each.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import typer
import yaml
from rich.console import Console
from rich.table import Table

BENCHES: dict[str, str] = {
    "sim": "ocra.bench.sim:bench_sim",
    "perception": "ocra.bench.perception:bench_perception",
    "tactile": "ocra.bench.tactile:bench_tactile",
    "policy": "ocra.bench.policy:bench_policy",
    "deploy": "ocra.bench.deploy:bench_deploy",
    "scale": "ocra.bench.scale:bench_scale",
}


def parse_args(pairs: list[str], fn) -> dict:
    """`KEY=VALUE` pairs (VALUE read as YAML: 4.5, [6, 12], ours) for the benchmark's own keywords."""
    import inspect

    known = [n for n in inspect.signature(fn).parameters if n != "quick"]
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or key not in known:
            raise typer.BadParameter(f"--arg {pair!r}: expected KEY=VALUE with KEY one of {known or 'none'}")
        out[key] = yaml.safe_load(value)
    return out


def _resolve(name: str):
    if name not in BENCHES:
        raise typer.BadParameter(f"unknown benchmark '{name}'; known: {', '.join(sorted(BENCHES))}")
    module, func = BENCHES[name].split(":")
    return getattr(importlib.import_module(module), func)


def bench(
    name: str = typer.Argument(..., help=f"one of: {', '.join(sorted(BENCHES))}"),
    json_path: Path | None = typer.Option(None, "--json", help="also write the figures as one flat JSON object"),
    quick: bool = typer.Option(False, "--quick", help="fewer repetitions (smoke run, noisier figures)"),
    arg: list[str] = typer.Option(None, "--arg", help="KEY=VALUE for the benchmark's own options "
                                  "(e.g. scale: episodes=[6,12,24] duration=4.5 train_steps=100)"),
) -> None:
    """Run one benchmark and print its figures (as a table and as JSON)."""
    fn = _resolve(name)
    figures = fn(quick=quick, **parse_args(arg or [], fn))
    table = Table(title=f"ocra bench {name}")
    table.add_column("figure")
    table.add_column("value", justify="right")
    for k, v in figures.items():
        table.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    console = Console()
    console.print(table)
    text = json.dumps(figures, sort_keys=True)
    console.print(text, highlight=False, soft_wrap=True)
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(figures, indent=2, sort_keys=True) + "\n")
