"""Perception on each rig preset, against truth and by the truth-free quality figures.

    python tools/rig_check.py --task stack --episodes 3 --seed 500 --out build/rig-check \
        [--rig parallel --rig converging] [--depth stereo --depth sensor] [--shift-mm 5 ...] [--json F]

For each `simulate.rig` preset (or `random`, `random+look`, `random+clutter`: per-episode rigs,
and looks, and clutter, drawn by `simulate.randomise`) it simulates a few demonstrations (no tactile pads: perception
only), runs `ocra perceive` on them with each depth backend, and prints, per rig and backend,
the truth errors (depth on the manipulated object, a body point's track) beside the figures a
user without truth gets (metrics/quality: depth on the object per view, cross-view agreement,
registration residual, failed steps). `--shift-mm D` also perceives the first rig's episodes
with sensor depth after moving cam1 D mm along x in rig.json only, i.e. a camera bumped after
calibration: truth and figures then show what a bad extrinsic does. docs/sim.md, "Rig presets".
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import typer

os.environ.setdefault("MUJOCO_GL", "egl")


# `--rig random`: every episode its own rig around the parallel pair's workspace
# (simulate.randomise.rig); `random+look`: its own lights and textures as well; `random+clutter`:
# and its own clutter (count, kinds and shades)
RANDOMISED = {"random": ("rig",), "random+look": ("rig", "lights", "textures"),
              "random+clutter": ("rig", "lights", "textures", "distractors")}


def simulate(task: str, rig: str, n: int, seed: int, out: Path) -> Path:
    from sim.config import load_sim_config
    from sim.demos import generate_task

    switches = {f"simulate.randomise.{k}": True for k in RANDOMISED.get(rig, ())}
    preset = "parallel" if rig in RANDOMISED else rig
    cfg = load_sim_config(overrides={"simulate.rig": preset, "simulate.cameras": {}, **switches})
    generate_task(task, n, seed=seed, out_root=out, cfg=cfg)
    return out / task


def shifted_copy(task_dir: Path, camera: str, shift_mm: float, out: Path) -> Path:
    """task_dir's episodes (linked) with `camera` moved shift_mm along world x in rig.json."""
    from pipeline.formats import read_rig, write_rig

    dst = out / task_dir.name
    (dst / "episodes").mkdir(parents=True, exist_ok=True)
    for ep in sorted((task_dir / "episodes").iterdir()):
        link = dst / "episodes" / ep.name
        if not link.exists():
            link.symlink_to(ep.resolve(), target_is_directory=True)
    rig = read_rig(task_dir)
    cam = rig.cameras[camera]
    T = cam.T_world_cam.copy()
    T[0, 3] += shift_mm / 1000.0
    cams = {**rig.cameras, camera: dataclasses.replace(cam, T_world_cam=T)}
    write_rig(dst, dataclasses.replace(rig, cameras=cams))
    return dst


def row(rig: str, depth: str, shift_mm: float, res: dict) -> dict:
    q = res["quality"]
    return {
        "rig": rig, "depth": depth, "cam1_shift_mm": shift_mm,
        "truth_object_depth_err_mm": res["depth"].get("object_median_abs_err_mm"),
        "truth_body_point_err_mm": res["trajectories"].get("body_point_err_mm_median"),
        "truth_drift_mm_median": res["trajectories"].get("drift_mm_median"),
        "object_depth_valid": q["object_depth_valid"],
        "cross_view_agreement": q.get("cross_view_agreement"),
        "inlier_rmse_mm_median": q["inlier_rmse_mm_median"],
        "flagged_step_fraction": q["flagged_step_fraction"],
        "quality_ok": q["ok"],
        "off": [c["figure"] for c in q["checks"] if not c["ok"]],
    }


def _fmt(v) -> str:
    if isinstance(v, dict):
        return " / ".join(_fmt(x) for x in v.values())
    if isinstance(v, float):
        return f"{v:.3g}"
    return "-" if v is None else str(v)


def main(task: str = typer.Option("stack"), episodes: int = typer.Option(3, min=1), seed: int = typer.Option(500),
         out: Path = typer.Option(Path("build/rig-check")),
         rig: list[str] = typer.Option(["parallel", "converging"],
                                       help="simulate.rig presets, or random / random+look / random+clutter "
                                            "(per-episode rigs)"),
         depth: list[str] = typer.Option(["stereo", "sensor"], help="depth.backend values"),
         shift_mm: list[float] = typer.Option([], help="cam1 moved this far after calibration"),
         json_out: Path = typer.Option(None, "--json")) -> None:
    from stages.perceive import perceive

    if shift_mm and rig[0] in RANDOMISED:
        raise typer.BadParameter("--shift-mm moves cam1 in the task's rig.json; the first --rig must be a preset")
    rows = []
    for r in rig:
        raw = simulate(task, r, episodes, seed, out / r / "raw")
        for d in depth:
            rows.append(row(r, d, 0.0, perceive(raw, out / r / d, overrides={"depth.backend": d})))
        for s in shift_mm if r == rig[0] else []:
            moved = shifted_copy(raw, "cam1", s, out / r / f"raw-cam1+{s:g}mm")
            rows.append(row(r, "sensor", s, perceive(moved, out / r / f"sensor-cam1+{s:g}mm",
                                                     overrides={"depth.backend": "sensor"}, validate_input=False)))
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |\n|" + "---|" * len(keys))
    for x in rows:
        print("| " + " | ".join(_fmt(x[k]) for k in keys) + " |")
    doc = {"task": task, "episodes": episodes, "seed": seed, "rows": rows}
    print(json.dumps(doc, default=lambda o: float(o) if isinstance(o, np.floating) else str(o)))
    if json_out:
        json_out.parent.mkdir(parents=True, exist_ok=True)
        json_out.write_text(json.dumps(doc, indent=1, default=float))


if __name__ == "__main__":
    typer.run(main)
