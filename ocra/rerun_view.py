"""Rerun recordings (.rrd) of an episode or a closed-loop trial, on one timeline (`frame` / `step`).

`ocra show episode TASK_DIR EPISODE --out F.rrd` reads, for one episode, whatever of these exists
(missing artifacts are skipped and named in the returned summary):

    TASK_DIR/rig.json, episodes/<id>/<cam>.mp4      world/cameras/<cam> (pinhole + pose), the video
                                                    itself as a video asset with a frame reference per frame
    DATA/depth/<task>/<id>.zarr  depth (cam, T, H, W) m     world/cameras/<cam>/depth   DepthImage
    DATA/masks/<task>/<id>.zarr  labels (cam, T, H, W)      world/cameras/<cam>/masks   SegmentationImage
    DATA/clouds/<task>/<id>.zarr object_cloud (T, N, 4)     world/object_cloud          Points3D, class = label
    DATA/trajectories/<task>/<id>.zarr poses (T, 4, 4)      world/object (moving Transform3D), world/object_path
    TASK_DIR/episodes/<id>/tactile.zarr frames (pad, T, H, W) tactile/<pad>/particles   Image (gray)
    DATA/tactile_forces/<task>/<id>.zarr force_field, totals  tactile/<pad>/normal (colour-mapped Image),
                                                    tactile/<pad>/shear (Arrows2D), tactile/<pad>/force/* Scalars

`ocra show trial VARIANT_DIR INDEX --out F.rrd` reads reports/evaluate/<task>/<variant>/:
trial_XX.mp4 (both cameras side by side: camera/<cam>), trials.json (outcome, events:
events TextLog) and, when the runner recorded it, trial_XX.trace.npz (deploy/trace.py: the
perceived object pose, the predicted chunk as TCP targets, commanded and measured grip force).

rerun-sdk is the optional extra `ocra[viz]`; without it these raise a ViewerMissing error that
says what to install.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline import store
from pipeline.formats import Episode, read_rig

RERUN_INSTALL = "pip install 'rerun-sdk>=0.46,<0.47'  (or: pip install -e '.[viz]')"


class ViewerMissing(RuntimeError):
    """rerun-sdk is not installed."""


def _rerun():
    try:
        import rerun as rr
    except ModuleNotFoundError:
        raise ViewerMissing(f"the Rerun view needs rerun-sdk: {RERUN_INSTALL}") from None
    return rr


def _open_recording(name: str, out: Path):
    rr = _rerun()
    rec = rr.RecordingStream(f"ocra_{name}", recording_id=name)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    rec.save(str(out))
    return rr, rec


def _optional(path: Path, names: list[str] | None = None) -> tuple[dict, dict] | None:
    return store.read_zarr(path, names) if (path / "zarr.json").exists() else None


def _log_cameras(rr, rec, episode: Episode, rig) -> list[str]:
    logged = []
    for cam, c in rig.cameras.items():
        base = f"world/cameras/{cam}"
        T = np.asarray(c.T_world_cam)
        rec.log(base, rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]), static=True)
        rec.log(base, rr.Pinhole(image_from_camera=np.asarray(c.K), width=c.width, height=c.height,
                                 camera_xyz=rr.ViewCoordinates.RDF), static=True)
        video = episode.video_path(cam)
        if video.is_file():
            asset = rr.AssetVideo(path=str(video))
            rec.log(f"{base}/rgb", asset, static=True)
            stamps = asset.read_frame_timestamps_nanos()
            rec.send_columns(f"{base}/rgb", indexes=[rr.TimeColumn("frame", sequence=np.arange(len(stamps)))],
                             columns=rr.VideoFrameReference.columns_nanos(stamps))
            logged.append(f"{base}/rgb")
    return logged


def _log_images(rr, rec, depth, masks, cams: list[str], label_names: list[str]) -> list[str]:
    logged = []
    if masks is not None and label_names:
        rec.log("world/cameras", rr.AnnotationContext([(i, n) for i, n in enumerate(label_names)]), static=True)
    for k, cam in enumerate(cams):
        base = f"world/cameras/{cam}"
        for t in range(depth.shape[1] if depth is not None else 0):
            rec.set_time("frame", sequence=t)
            d = np.nan_to_num(depth[k, t], nan=0.0, posinf=0.0)
            rec.log(f"{base}/depth", rr.DepthImage(np.round(d * 1000).astype(np.uint16), meter=1000.0))
        for t in range(masks.shape[1] if masks is not None else 0):
            rec.set_time("frame", sequence=t)
            rec.log(f"{base}/masks", rr.SegmentationImage(masks[k, t]))
        logged += [f"{base}/{n}" for n, a in (("depth", depth), ("masks", masks)) if a is not None]
    return logged


def _log_clouds_and_trajectory(rr, rec, clouds, poses, label_names: list[str]) -> list[str]:
    logged = []
    if clouds is not None:
        rec.log("world/object_cloud", rr.AnnotationContext([(i, n) for i, n in enumerate(label_names)]), static=True)
        obj, n_valid = clouds["object_cloud"], clouds.get("n_valid")
        for t in range(len(obj)):
            rec.set_time("frame", sequence=t)
            pts = obj[t, : int(n_valid[t])] if n_valid is not None else obj[t]
            rec.log("world/object_cloud", rr.Points3D(pts[:, :3], class_ids=pts[:, 3].astype(np.uint16), radii=0.002))
        logged.append("world/object_cloud")
    if poses is not None:
        rec.log("world/object_path", rr.LineStrips3D([poses[:, :3, 3]], colors=[255, 200, 0]), static=True)
        rec.log("world/object/axes", rr.Arrows3D(origins=np.zeros((3, 3)), vectors=np.eye(3) * 0.05,
                                                 colors=[[255, 0, 0], [0, 255, 0], [0, 0, 255]]), static=True)
        for t, T in enumerate(poses):
            rec.set_time("frame", sequence=t)
            rec.log("world/object", rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        logged += ["world/object", "world/object_path"]
    return logged


def colour_map(values: np.ndarray, vmax: float) -> np.ndarray:
    """(h, w) values -> (h, w, 3) uint8 turbo colours over [0, vmax]."""
    import cv2

    scaled = np.clip(values / max(vmax, 1e-9), 0.0, 1.0)
    return cv2.applyColorMap((scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1].copy()


def _log_tactile(rr, rec, particles, forces) -> list[str]:
    logged = []
    if particles is not None:
        frames, pads = particles
        for p, pad in enumerate(pads):
            for t in range(frames.shape[1]):
                rec.set_time("frame", sequence=t)
                rec.log(f"tactile/{pad}/particles", rr.Image(frames[p, t], color_model="L"))
            logged.append(f"tactile/{pad}/particles")
    if forces is not None:
        ff, totals, pads = forces
        vmax = float(np.percentile(ff[:, :, 0], 99.9)) if ff.size else 1.0
        h, w = ff.shape[-2:]
        yy, xx = np.mgrid[0:h, 0:w]
        origins = np.stack([xx.ravel(), yy.ravel()], axis=1).astype(np.float32)
        for p, pad in enumerate(pads):
            for t in range(ff.shape[1]):
                rec.set_time("frame", sequence=t)
                f = ff[p, t].astype(np.float32)
                rec.log(f"tactile/{pad}/normal", rr.Image(colour_map(f[0], vmax)))
                shear = np.stack([f[1].ravel(), f[2].ravel()], axis=1)
                rec.log(f"tactile/{pad}/shear", rr.Arrows2D(origins=origins, vectors=shear * (2.0 / max(vmax, 1e-9))))
                for c, name in enumerate(("normal", "shear_x", "shear_y")):
                    rec.log(f"tactile/{pad}/force/{name}", rr.Scalars(float(totals[p, t, c])))
            logged += [f"tactile/{pad}/normal", f"tactile/{pad}/shear", f"tactile/{pad}/force"]
    return logged


def _pad_names(artifact, key: str, axis: int, fallbacks: list[list[str]]) -> list[str]:
    """The pads' names: the artifact's own `pads` attribute, else the first fallback of the right length."""
    if artifact is None:
        return []
    n = artifact[0][key].shape[axis]
    for names in [list(artifact[1].get("pads", [])), *fallbacks]:
        if len(names) == n:
            return names
    return [f"pad{i}" for i in range(n)]


def record_episode(task_dir: Path, episode_id: str, out: Path, data: Path = Path("data")) -> dict:
    """Write the episode's recording to `out`; returns {entities, frames, missing, bytes}."""
    task_dir, data = Path(task_dir), Path(data)
    episode = Episode(task_dir, episode_id)
    meta, rig = episode.meta(), read_rig(task_dir)
    task = task_dir.name

    def art(stage: str) -> Path:
        return data / stage / task / f"{episode_id}.zarr"

    depth = _optional(art("depth"), ["depth"])
    masks = _optional(art("masks"), ["labels"])
    clouds = _optional(art("clouds"), ["object_cloud", "n_valid"])
    traj = _optional(art("trajectories"), ["poses"])
    tac_raw = _optional(episode.dir / "tactile.zarr", ["frames"])
    tac_forces = _optional(art("tactile_forces"), ["force_field", "totals"])
    names = ["background", meta.prompts.manipulated, *meta.prompts.context]
    if masks is not None:
        names = list(masks[1].get("label_names", names))
    rr, rec = _open_recording(f"{task}_{episode_id}", out)
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        entities = _log_cameras(rr, rec, episode, rig)
        entities += _log_images(rr, rec, depth[0]["depth"] if depth else None, masks[0]["labels"] if masks else None,
                                rig.camera_names, names)
        entities += _log_clouds_and_trajectory(rr, rec, clouds[0] if clouds else None,
                                               traj[0]["poses"] if traj else None, names)
        raw_pads = _pad_names(tac_raw, "frames", 0, [list(rig.tactile_pads)])
        force_pads = _pad_names(tac_forces, "force_field", 0, [raw_pads, list(rig.tactile_pads)])
        entities += _log_tactile(rr, rec, (tac_raw[0]["frames"], raw_pads) if tac_raw else None,
                                 (tac_forces[0]["force_field"], tac_forces[0]["totals"], force_pads) if tac_forces else None)
    finally:
        rec.flush()
        rec.disconnect()
    missing = [s for s, a in (("depth", depth), ("masks", masks), ("clouds", clouds), ("trajectories", traj),
                              ("tactile", tac_raw), ("tactile_forces", tac_forces)) if a is None]
    return {"entities": entities, "frames": meta.n_frames, "missing": missing, "bytes": Path(out).stat().st_size}


def record_trial(variant_dir: Path, index: int, out: Path) -> dict:
    """Write trial `index` of a variant's evaluation (reports/evaluate/<task>/<variant>/) to `out`."""
    from deploy.trace import TrialTrace, trace_path

    variant_dir = Path(variant_dir)
    video = variant_dir / f"trial_{index:02d}.mp4"
    trials_file = variant_dir / "trials.json"
    trials = json.loads(trials_file.read_text()) if trials_file.is_file() else []
    if not video.is_file() and index >= len(trials):
        raise FileNotFoundError(f"{variant_dir}: no trial {index} ({video.name} and trials.json entry missing)")
    trial = trials[index] if index < len(trials) else {}
    trace = TrialTrace.load(trace_path(video)) if trace_path(video).is_file() else None
    rr, rec = _open_recording(f"{variant_dir.parent.name}_{variant_dir.name}_{index:02d}", out)
    entities, steps = [], 0
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        if video.is_file():
            asset = rr.AssetVideo(path=str(video))
            rec.log("camera/side_by_side", asset, static=True)
            stamps = asset.read_frame_timestamps_nanos()
            steps = len(stamps)
            rec.send_columns("camera/side_by_side", indexes=[rr.TimeColumn("step", sequence=np.arange(steps))],
                             columns=rr.VideoFrameReference.columns_nanos(stamps))
            entities.append("camera/side_by_side")
        summary = f"outcome {trial.get('outcome')}: {trial.get('reason')} {trial.get('stop_detail') or ''}".strip()
        rec.log("events", rr.TextLog(summary), static=True)
        for text in trial.get("events", []):
            rec.log("events", rr.TextLog(text))
        entities.append("events")
        if trace is not None:
            entities += trace.log_to_rerun(rr, rec)
            steps = max(steps, len(trace.step))
    finally:
        rec.flush()
        rec.disconnect()
    return {"entities": entities, "steps": steps, "trace": trace is not None, "bytes": Path(out).stat().st_size}


def read_recording(path: Path) -> dict[str, dict]:
    """{entity: {"rows": logged rows on a timeline, "static": rows logged static, "columns": [...]}}
    read back with rerun's own .rrd reader (rerun.chunk.RrdReader)."""
    rr = _rerun()
    out: dict[str, dict] = {}
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        e = out.setdefault(chunk.entity_path, {"rows": 0, "static": 0, "columns": set()})
        e["static" if chunk.is_static else "rows"] += chunk.num_rows
        e["columns"].update(chunk.to_record_batch().schema.names)
    return out


def recorded_array(path: Path, entity: str, column_suffix: str, row: int = 0) -> np.ndarray:
    """The raw values of one logged component (e.g. an image buffer) at a row, from the .rrd."""
    rr = _rerun()
    rows = []
    for chunk in rr.chunk.RrdReader(str(path)).stream():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        col = next((n for n in batch.schema.names if n.endswith(column_suffix)), None)
        if col is not None:
            rows += batch.column(col).to_pylist()
    if row >= len(rows):
        raise IndexError(f"{path}: {entity} has {len(rows)} rows of '{column_suffix}', asked for row {row}")
    value = rows[row]
    while isinstance(value, list) and len(value) == 1 and isinstance(value[0], list):
        value = value[0]
    return np.asarray(value)
