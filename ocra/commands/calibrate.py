"""`ocra calibrate`: the rig's cameras, world frame and robot base from ChArUco board images.

    ocra calibrate CALIB_DIR --rig data/raw/my_task/rig.json --json calib.json
    ocra calibrate --sim /tmp/calib --rig /tmp/rig.json     # render a simulated board set first

Reads the calibration folder (docs/calibrate.md), writes or updates rig.json atomically (an
existing rig's tactile pads are kept), prints the reprojection error per camera and the
hand-eye residual, and names every view that is off. Exit 0: calibrated; 1: calibrated but
some views are off (rig.json written, check them); 2: could not calibrate.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

COMMAND_NAME = "calibrate"


def _fail(message: str) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {message}", soft_wrap=True, highlight=False)
    raise typer.Exit(2)


def _rig_path(rig: Path) -> Path:
    return rig if rig.suffix == ".json" else rig / "rig.json"


def command(
    folder: Path = typer.Argument(..., help="calibration folder: views/, table/, optional handeye/"),
    rig: Path = typer.Option(..., help="rig.json (or its task folder) to write or update"),
    json_out: Path = typer.Option(None, "--json", help="write the figures to this JSON file"),
    sim: bool = typer.Option(False, "--sim", help="first render a simulated board set into FOLDER"),
    size: int = typer.Option(224, help="--sim: image size (square), pixels"),
    seed: int = typer.Option(0, help="--sim: seed of the board poses"),
) -> None:
    """Calibrate the rig: K and distortion per camera, camera-to-world poses, robot base."""
    import json

    from pipeline.calibration.session import calibrate
    from pipeline.calibration.solve import CalibrationError
    from pipeline.calibration.config import CalibrateParams
    from pipeline.config import ParamsError, load_section, params_path
    from pipeline.formats import FormatError, read_rig, write_json_atomic, write_rig

    try:
        params = load_section("calibrate") if params_path().is_file() else CalibrateParams()  # no params.yaml: defaults
    except ParamsError as e:
        _fail(str(e))
    if sim:
        from sim.calibration_board import render_board_set

        render_board_set(folder, params.board, seed=seed, width=size, height=size)
        truth = json.loads((folder / "truth.json").read_text())
        # the simulated table board lies where the simulator put it: the world frame follows it
        params = dataclasses.replace(params, table_origin_m=tuple(truth["table_origin_m"]))
    rig_file = _rig_path(rig)
    try:
        previous = read_rig(rig_file.parent) if rig_file.is_file() else None
        cal = calibrate(folder, params, previous)
    except (FormatError, CalibrationError) as e:
        _fail(str(e))
    write_rig(rig_file.parent, cal.rig)
    _print(cal, rig_file)
    if json_out is not None:
        write_json_atomic(json_out, cal.figures)
    if cal.problems:
        raise typer.Exit(1)


def _print(cal, rig_file: Path) -> None:
    console = Console()
    table = Table(title=f"calibration -> {rig_file}")
    for col in ("camera", "fx", "fy", "cx", "cy", "views px RMS", "table px", "stereo px"):
        table.add_column(col, justify="right")
    for c, cam in cal.rig.cameras.items():
        stereo = cal.stereo_px.get(c)
        table.add_row(c, f"{cam.fx:.2f}", f"{cam.fy:.2f}", f"{cam.cx:.2f}", f"{cam.cy:.2f}",
                      f"{cal.reprojection_px[c]:.3f}", f"{cal.table_px.get(c, float('nan')):.3f}",
                      "reference" if stereo is None else f"{stereo:.3f}")
    console.print(table)
    if cal.hand_eye is not None:
        he = cal.hand_eye
        console.print(f"hand-eye: residual {he.rot_residual_deg:.3f} deg / {he.trans_residual_mm:.2f} mm RMS "
                      f"over {len(he.view_rot_deg)} views, {he.rms_px:.3f} px")
    truth_keys = [k for k in ("focal_err_pct", "principal_point_err_px", "extrinsic_rot_err_deg",
                              "extrinsic_trans_err_mm", "handeye_rot_err_deg", "handeye_trans_err_mm")
                  if k in cal.figures]
    if truth_keys:
        console.print("against the simulator's truth: " + ", ".join(f"{k} {cal.figures[k]}" for k in truth_keys))
    err = Console(stderr=True)
    for note in cal.notes:
        err.print(f"[dim]note[/] {note}", soft_wrap=True, highlight=False)
    for p in cal.problems:
        err.print(f"[yellow]off[/] {p}", soft_wrap=True, highlight=False)
