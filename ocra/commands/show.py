"""`ocra show cloud PATH --frame K --out F`: one frame's point cloud as a PLY file and a PNG.
`ocra show episode TASK_DIR EPISODE --out F.rrd` and `ocra show trial VARIANT_DIR INDEX --out F.rrd`:
Rerun recordings (ocra/rerun_view.py; needs the `viz` extra).

PATH is a clouds artifact (<ep>.zarr from the clouds stage or `ocra perceive`) or a raw
episode folder; for an episode the artifact in data/clouds/<task>/ is used when it exists,
otherwise frame K is computed on the spot with params.yaml's depth and masks settings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import typer

app = typer.Typer(help="Pictures of what the pipeline made (point clouds, Rerun recordings).", no_args_is_help=True)


def _outputs(out: Path | None, default_stem: str) -> tuple[Path, Path]:
    base = out if out is not None else Path(default_stem)
    if base.suffix in (".ply", ".png"):
        base = base.with_suffix("")
    return base.with_name(base.name + ".ply"), base.with_name(base.name + ".png")


def _from_artifact(path: Path, frame: int):
    from pipeline import store

    g = store.open_zarr(path)
    if "object_cloud" not in g:
        raise typer.BadParameter(f"{path}: not a clouds artifact (no 'object_cloud')")
    T = g["object_cloud"].shape[0]
    if not 0 <= frame < T:
        raise typer.BadParameter(f"--frame {frame}: {path} has frames 0..{T - 1}")
    obj = np.asarray(g["object_cloud"][frame])
    n_valid = int(g["n_valid"][frame]) if "n_valid" in g else len(obj)
    scene = np.asarray(g["scene_cloud"][frame])
    rgb = np.asarray(g["scene_rgb"][frame]) if "scene_rgb" in g else None
    return obj[:n_valid], scene, rgb


def _from_episode(ep_dir: Path, frame: int):
    """Frame `frame` of a raw episode: the DVC artifact if there is one, else computed now."""
    from pipeline import store
    from pipeline.clouds.fuse import frame_clouds
    from pipeline.depth import estimate_depth, read_frames
    from pipeline.formats import Episode, read_rig
    from pipeline.masks.backends import segment_episode
    from stages.perceive import stage_params
    from pipeline.tasks import stage_dir

    ep = Episode(ep_dir.parent.parent, ep_dir.name)
    art = stage_dir("clouds", ep.task_dir.name) / f"{ep.episode_id}.zarr"
    if art.exists():
        return _from_artifact(art, frame)
    rig, meta = read_rig(ep.task_dir), ep.meta()
    if not 0 <= frame < meta.n_frames:
        raise typer.BadParameter(f"--frame {frame}: {ep.dir} has frames 0..{meta.n_frames - 1}")
    frames = read_frames(ep, rig, meta.n_frames)
    depth = estimate_depth(stage_params("depth"), ep, rig, {c: v[frame:frame + 1] for c, v in frames.items()},
                           frame_indices=[frame]).depth[:, 0]
    masks_art = stage_dir("masks", ep.task_dir.name) / f"{ep.episode_id}.zarr"
    if masks_art.exists():
        labels = np.asarray(store.open_zarr(masks_art)["labels"][:, frame])
    else:  # masks track objects from frame 0, so segment up to the frame asked for
        labels = segment_episode(stage_params("masks"), ep, rig, {c: v[: frame + 1] for c, v in frames.items()},
                                 meta.prompts).labels[:, frame]
    cams = list(rig.cameras.values())
    fc = frame_clouds(list(depth), cams, stage_params("clouds"), labels=list(labels),
                      rgbs=[frames[c][frame] for c in rig.cameras])
    return fc.object_cloud[: fc.n_valid], fc.scene_cloud, fc.scene_rgb


@app.command("cloud")
def cloud(
    path: Path = typer.Argument(..., help="A clouds artifact (<ep>.zarr) or a raw episode folder."),
    frame: int = typer.Option(0, "--frame", "-k", min=0, help="Frame index."),
    out: Path | None = typer.Option(None, "--out", "-o", help="Output stem: writes F.ply and F.png."),
    scene: bool = typer.Option(False, "--scene", help="Show the scene cloud (no masks) instead of the object cloud."),
) -> None:
    """Write frame K's object cloud (coloured by label: red = manipulated) as PLY + PNG."""
    from rich.console import Console

    from pipeline.clouds.io import label_colours, render_png, write_ply

    console = Console()
    if not path.exists():
        raise typer.BadParameter(f"{path}: no such file or folder")
    try:
        obj, scene_pts, scene_rgb = (_from_artifact(path, frame) if (path / "zarr.json").exists()
                                     else _from_episode(path, frame))
    except ValueError as e:  # stage errors name the episode, view and frame
        console.print(f"[red]error:[/red] {e}", soft_wrap=True, highlight=False)
        raise typer.Exit(2) from None
    if scene or len(obj) == 0:
        if not scene:
            console.print(f"[yellow]frame {frame}: the object cloud is empty; showing the scene cloud[/yellow]")
        pts, cols, labels, what = scene_pts, scene_rgb, None, "scene"
    else:
        pts, cols, labels, what = obj[:, :3], label_colours(obj[:, 3]), obj[:, 3], "object"
    stem = f"cloud_{path.stem}_{frame:04d}_{what}"
    ply, png = _outputs(out, stem)
    write_ply(ply, pts, colors=cols, labels=labels)
    render_png(png, pts, cols, title=f"{path} frame {frame}: {what} cloud, {len(pts)} points")
    console.print(f"[green]wrote[/green] {ply} and {png} ({len(pts)} points)")


def _report_recording(out: Path, summary: dict, what: str) -> None:
    from rich.console import Console

    console = Console()
    console.print(f"[green]wrote[/green] {out} ({summary['bytes'] / 2**20:.1f} MB, {what}); open it with `rerun {out}`")
    console.print("entities: " + ", ".join(summary["entities"]), soft_wrap=True, highlight=False)
    if summary.get("missing"):
        console.print(f"[yellow]not shown (no artifact yet):[/yellow] {', '.join(summary['missing'])}")


@app.command("episode")
def episode(
    task_dir: Path = typer.Argument(..., help="The raw task folder (rig.json + episodes/<id>/)."),
    episode_id: str = typer.Argument(..., help="Episode id, e.g. 000003."),
    out: Path = typer.Option(..., "--out", "-o", help="The Rerun recording to write (.rrd)."),
    data: Path = typer.Option(Path("data"), "--data", help="Artifacts root: DATA/<stage>/<task>/<episode>.zarr."),
) -> None:
    """A Rerun recording of one episode: cameras, depth, masks, clouds, trajectory, touch."""
    from ocra.rerun_view import ViewerMissing, record_episode

    try:
        summary = record_episode(task_dir, episode_id, out, data)
    except (ViewerMissing, FileNotFoundError, ValueError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    _report_recording(out, summary, f"{summary['frames']} frames")


@app.command("trial")
def trial(
    variant_dir: Path = typer.Argument(..., help="A variant's evaluation folder: reports/evaluate/<task>/<variant>/."),
    index: int = typer.Argument(..., min=0, help="Trial number (trial_XX.mp4)."),
    out: Path = typer.Option(..., "--out", "-o", help="The Rerun recording to write (.rrd)."),
) -> None:
    """A Rerun recording of one closed-loop trial: video, events and (when traced) chunks and grip force."""
    from ocra.rerun_view import ViewerMissing, record_trial

    try:
        summary = record_trial(variant_dir, index, out)
    except (ViewerMissing, FileNotFoundError, ValueError) as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from None
    _report_recording(out, summary, f"{summary['steps']} steps" + ("" if summary["trace"] else ", no trace recorded"))
