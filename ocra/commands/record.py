"""`ocra record TASK_DIR`: one demonstration from the rig's cameras and pads into the raw format.

    ocra record data/recordings/my_pour --seconds 15
    ocra record /tmp/replay --source cam0=cam0.mp4 --source cam1=cam1.mp4 --manipulated "red cup"

Sources come from params.yaml `record` (RealSense serials, UVC device indices or video files,
per rig camera and pad); `--source NAME=SPEC` overrides one. TASK_DIR/rig.json must exist
(`ocra calibrate`). Prompts: --manipulated/--context, else tasks.<TASK_DIR name>.prompts.
Shows a live preview window where a display exists, else a progress line; dropped or late
frames are reported at the end and kept in meta.json / timestamps.json. Exit 2 when a device
is missing or the rig and the sources disagree.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import typer
from rich.console import Console

COMMAND_NAME = "record"


def _fail(message: str) -> None:
    Console(stderr=True).print(f"[red]error:[/red] {message}", soft_wrap=True, highlight=False)
    raise typer.Exit(2)


def _prompts(task: str, manipulated: str | None, context: list[str] | None):
    from pipeline.formats import Prompts

    if manipulated:
        return Prompts(manipulated.strip(), tuple(c.strip() for c in context or ()))
    try:
        from pipeline.tasks import load_tasks

        spec = load_tasks().get(task)
    except Exception:  # noqa: BLE001 - no params.yaml, or no tasks: the options must say it
        spec = None
    if spec is None or spec.prompts is None or not spec.prompts.manipulated:
        _fail(f"no prompts for task {task!r}: pass --manipulated (and --context), or set tasks.{task}.prompts")
    return spec.prompts.to_prompts()


def _with_overrides(params, overrides: list[str], rig):
    cams, pads = dict(params.cameras), dict(params.pads)
    for o in overrides:
        name, sep, spec = o.partition("=")
        if not sep or not name or not spec:
            _fail(f"--source {o!r}: expected NAME=SPEC, e.g. cam0=realsense:1234 or left=2 or cam0=video.mp4")
        (pads if name in rig.tactile_pads else cams)[name] = spec
    return dataclasses.replace(params, cameras=cams, pads=pads)


class _Preview:
    """A window with every stream where OpenCV has a GUI and a display exists, else a rich line."""

    def __init__(self, mode: str, console: Console) -> None:
        self.window = False
        if mode == "auto" and (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            import cv2

            try:
                cv2.namedWindow("ocra record", cv2.WINDOW_NORMAL)
                self.window = True
            except cv2.error:  # headless OpenCV build: no window support
                pass
        self.console, self.status = console, console.status("waiting for every stream's first frame")
        self.status.start()

    def __call__(self, k: int, frames: dict, report) -> None:
        drops = sum(len(v) for v in report.dropped.values()) + sum(len(v) for v in report.late.values())
        self.status.update(f"recording: frame {k + 1}, dropped/late {drops} (Ctrl-C to stop)")
        if self.window:
            import cv2
            import numpy as np

            h = max(f.shape[0] for f in frames.values())
            tiles = [cv2.resize(f if f.ndim == 3 else cv2.cvtColor(f, cv2.COLOR_GRAY2RGB),
                                (int(f.shape[1] * h / f.shape[0]), h)) for f in frames.values()]
            cv2.imshow("ocra record", cv2.cvtColor(np.hstack(tiles), cv2.COLOR_RGB2BGR))
            cv2.waitKey(1)

    def close(self) -> None:
        self.status.stop()
        if self.window:
            import cv2

            cv2.destroyWindow("ocra record")


def command(
    task_dir: Path = typer.Argument(..., help="the task folder: rig.json (from ocra calibrate) and episodes/"),
    seconds: float = typer.Option(None, help="stop after this long (default record.seconds)"),
    source: list[str] = typer.Option(None, help="NAME=SPEC, overriding record.cameras / record.pads"),
    manipulated: str = typer.Option(None, help="text prompt of the manipulated object"),
    context: list[str] = typer.Option(None, help="text prompts of the context objects"),
) -> None:
    """Record one demonstration into TASK_DIR/episodes/<next id>/ (raw format, `ocra validate` checks it)."""
    from pipeline.recording.config import RecordParams
    from pipeline.config import ParamsError, load_section, params_path
    from pipeline.formats import FormatError, read_rig
    from pipeline.recording.recorder import RecordError, open_sources, record_episode

    try:
        params = load_section("record") if params_path().is_file() else RecordParams()  # no params.yaml: defaults
        rig = read_rig(task_dir)
    except (ParamsError, FormatError) as e:
        _fail(str(e))
    params = _with_overrides(params, source or [], rig)
    prompts = _prompts(task_dir.name, manipulated, context)
    console = Console()
    try:
        sources = open_sources(rig, params)
    except RecordError as e:
        _fail(str(e))
    preview = _Preview(params.preview, console)
    try:
        rec = record_episode(task_dir, rig, sources, prompts, params, seconds=seconds, on_frame=preview)
    except RecordError as e:
        _fail(str(e))
    finally:
        preview.close()
        for s in sources.values():
            s.close()
    console.print(f"[green]{rec.episode_dir}[/]: {rec.n_frames} frames at {rec.fps:g} fps "
                  f"(reference stream {rec.reference})")
    for line in rec.report.lines():
        Console(stderr=True).print(f"[yellow]dropped/late[/] {line}", soft_wrap=True, highlight=False)
    if rec.report.skipped_at_start:
        console.print(f"{rec.report.skipped_at_start} reference frame(s) before every stream had started were skipped")
