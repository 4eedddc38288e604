"""The `ocra` command line (typer + rich). Each command group lives in ocra/commands/."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import typer  # noqa: E402

from ocra import __version__  # noqa: E402
from ocra.commands import bench as bench_cmd  # noqa: E402
from ocra.commands import params as params_cmd  # noqa: E402
from ocra.commands import validate as validate_cmd  # noqa: E402

app = typer.Typer(
    name="ocra",
    help="Object-centric 3D and tactile priors: from demonstration videos to robot policies.",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)
app.command("validate")(validate_cmd.validate)
app.command("bench")(bench_cmd.bench)
app.add_typer(params_cmd.app, name="params")


def _register_optional() -> None:
    """Command groups from rooms that may be absent in a partial install."""
    import importlib

    groups = [
        ("ocra.commands.sim", "sim"),
        ("ocra.commands.perceive", None),
        ("ocra.commands.calibrate", None),
        ("ocra.commands.record", None),
        ("ocra.commands.show", "show"),
        ("ocra.commands.tactile", "tactile"),
        ("ocra.commands.train", "train"),
        ("ocra.commands.deploy", "deploy"),
        ("ocra.commands.export", "export"),
    ]
    for module, name in groups:
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as e:
            if e.name != module:
                raise
            continue
        if name is None:  # a single command module exposes `command`
            app.command(mod.COMMAND_NAME)(mod.command)
        else:
            app.add_typer(mod.app, name=name)


_register_optional()


@app.command("version")
def version() -> None:
    """Print the ocra version."""
    typer.echo(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
