"""Simulated demonstrations written in ocra's raw episode format.

``generate_task`` writes ``<out_root>/<task>/rig.json`` and ``episodes/<id>/`` for N episodes in
parallel (episode i uses seed + i); ``generate_episode`` writes one episode folder atomically
(built under a temporary sibling name, then renamed):

    meta.json          ocra.episode/1, source "sim", seed, extra (the world's, e.g. weight_sort's
                       weight class and mass)
    <camera>.mp4       RGB per rig camera, n_frames at fps
    depth.zarr         sensor depth, uint16 mm (camera, T, H, W), 0 = no measurement
    truth/truth.zarr   ocra.truth/1: object poses, depth, segmentation, pad forces/poses, ...

What is on the table, how the demonstrator moves and what counts as done are the task's world
(sim/tasks/<world>.py, ``world`` argument, default the task's name); this module is the shared
recording loop.

Physics runs at ``cfg.timestep`` (~2 ms, exactly 1/(fps*substeps)) and a frame is recorded
every ``substeps`` steps, so frame i shows the state at t = i / fps. Everything random comes
from ``np.random.SeedSequence(seed)``: the same (task, index, seed, cfg) gives byte-identical
truth arrays.

Extension hook (the tactile sensor plugs in here): pass ``hooks`` = factories (e.g. classes)
of objects implementing ``EpisodeHook``. Each episode builds fresh hooks; ``on_start`` sees
the ``EpisodeContext`` (scene, model, data, rig, objects with shapes, its own Generator),
``on_frame`` gets every ``FrameRecord`` (pad poses, pad forces, the object each pad touches
and that object's pose; the shape is in ``ctx.objects``), and ``on_finish`` may write extra
files into the (temporary) episode folder and return a dict merged into meta.json ``extra``.
A factory with a ``tactile_pads`` attribute (name -> TactilePad) adds them to rig.json.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.formats import (  # noqa: E402
    PAD_NAMES, SENSOR_DEPTH_FILE, TRUTH_DIR, TRUTH_FILE, TRUTH_SCHEMA, EpisodeMeta, Rig, TactilePad,
    episode_id, write_episode_rig, write_meta, write_rig)
from pipeline.store import atomic_path, clean_stale_temporaries, write_zarr  # noqa: E402
from pipeline.video import write_video  # noqa: E402
from sim.config import SimConfig  # noqa: E402
from sim.contacts import PadForceReader  # noqa: E402
from sim.render import RigRenderer, rig_cameras  # noqa: E402
from sim.randomise import Look, randomised  # noqa: E402
from sim.scenes import Scene, build_scene  # noqa: E402
from sim.sensor_depth import degrade_depth  # noqa: E402
from sim.tasks import World, world_for  # noqa: E402

SETTLE_S = 0.3  # physics before frame 0 so resting contacts settle
PAD_FORCE_CONVENTION = (
    "force the touching objects exert on each pad, in the pad frame (z = pad normal toward the "
    "object, x along the finger toward its tip): [normal (compression, >= 0), shear_x, shear_y], N")


# ----------------------------------------------------------------------------- hook API


@dataclass
class FrameRecord:
    """Everything recorded at one frame (t = index / fps). Arrays are per-frame copies."""

    index: int
    time: float
    phase: str  # demonstrator phase (one of its script's ``phases``)
    object_poses: np.ndarray  # (n_objects, 4, 4) T_world_object, order of ctx.objects
    pad_poses: np.ndarray  # (2, 4, 4) T_world_pad [left, right]
    pad_forces: np.ndarray  # (2, 3) [normal, shear_x, shear_y] in the pad frame, N
    pad_contact: np.ndarray  # (2,) index into ctx.objects of the object pressing each pad, -1 none
    demonstrator_pose: np.ndarray  # (4, 4)
    gripper_opening: float  # pad-to-pad gap, m
    rgb: np.ndarray  # (camera, H, W, 3) uint8
    depth: np.ndarray  # (camera, H, W) float32 metres
    segmentation: np.ndarray  # (camera, H, W) uint8 labels

    def contact_object_pose(self, pad: int) -> np.ndarray | None:
        k = int(self.pad_contact[pad])
        return None if k < 0 else self.object_poses[k]


@dataclass
class EpisodeContext:
    task: str
    index: int
    seed: int
    cfg: SimConfig
    scene: Scene
    model: mujoco.MjModel
    data: mujoco.MjData
    rig: Rig
    n_frames: int
    objects: list[dict[str, Any]]  # truth attrs "objects": name, label, role, shape, mass_kg
    rng: np.random.Generator  # for the hooks' own randomness (independent of everything else)
    meta_extra: dict[str, Any] = field(default_factory=dict)


class EpisodeHook(Protocol):
    def on_start(self, ctx: EpisodeContext) -> None: ...

    def on_frame(self, ctx: EpisodeContext, record: FrameRecord) -> None: ...

    def on_finish(self, ctx: EpisodeContext, episode_dir: Path) -> dict[str, Any] | None: ...


HookFactory = Callable[[], EpisodeHook]


# ----------------------------------------------------------------------------- helpers


def _pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = xmat.reshape(3, 3)
    T[:3, 3] = xpos
    return T


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return x


def _build(task: str, index: int, seed: int, cfg: SimConfig, gripper: str, world: World | None = None,
           look: Look | None = None):
    """The episode's scene, model, data and seed streams; ``cfg`` and ``look``: from ``randomised``."""
    world = world or world_for(task)
    root = np.random.SeedSequence(seed)
    scene_ss, demo_ss, sensor_ss, hook_ss, video_ss = root.spawn(5)
    scene = build_scene(task, np.random.default_rng(scene_ss), cfg, gripper, world.episode_variant(index),
                        world=world.name, look=look)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    model.opt.timestep = cfg.timestep
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rngs = {k: np.random.default_rng(s) for k, s in
            (("demo", demo_ss), ("sensor", sensor_ss), ("hook", hook_ss), ("video", video_ss))}
    return scene, model, data, rngs


def task_rig(task: str, cfg: SimConfig | None = None, tactile_pads: dict[str, TactilePad] | None = None,
             world: str | None = None) -> Rig:
    """The task's rig: cfg's cameras (with `randomise.rig`, the nominal rig; each episode then has
    its own rig.json as well)."""
    cfg = cfg or SimConfig()
    _, model, data, _ = _build(task, 0, 0, cfg, "demonstrator", world_for(task, world=world))
    cams = rig_cameras(model, data, cfg.camera_names, cfg.width, cfg.height)
    return Rig(cameras=cams, tactile_pads=dict(tactile_pads or {}), T_world_robot_base=np.eye(4))


# ----------------------------------------------------------------------------- one episode


@dataclass
class _Recording:
    """One episode's recorded arrays (frames along axis 0, or 1 for per-camera arrays)."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray
    sensor: np.ndarray
    obj_poses: np.ndarray
    pad_poses: np.ndarray
    pad_forces: np.ndarray
    pad_contact: np.ndarray
    hand_pose: np.ndarray
    opening: np.ndarray
    phase: np.ndarray

    @classmethod
    def empty(cls, C: int, T: int, H: int, W: int, n_objects: int) -> _Recording:
        return cls(np.empty((C, T, H, W, 3), np.uint8), np.empty((C, T, H, W), np.float32),
                   np.empty((C, T, H, W), np.uint8), np.empty((C, T, H, W), np.uint16),
                   np.empty((T, n_objects, 4, 4)), np.empty((T, 2, 4, 4)), np.empty((T, 2, 3)),
                   np.empty((T, 2), np.int16), np.empty((T, 4, 4)), np.empty(T), np.empty(T, np.uint8))

    def truth_arrays(self) -> dict[str, np.ndarray]:
        return {"object_poses": self.obj_poses, "depth": self.depth, "segmentation": self.seg,
                "pad_forces": self.pad_forces, "pad_poses": self.pad_poses, "pad_contact": self.pad_contact,
                "demonstrator_pose": self.hand_pose, "gripper_opening": self.opening, "phase": self.phase}


def _record(ctx: EpisodeContext, demo, pads: PadForceReader, hooks: list, rngs: dict) -> _Recording:
    """Settle, then step the demonstrator through the episode, recording every frame."""
    cfg, model, data, scene = ctx.cfg, ctx.model, ctx.data, ctx.scene
    fps, n_frames, sub, dt = cfg.fps, ctx.n_frames, cfg.substeps, cfg.timestep
    obj_bodies = [model.body(o.body).id for o in scene.objects]
    hand = model.body(scene.gripper.root_body).id
    jadr = [model.jnt_qposadr[model.joint(j).id] for j in scene.gripper.finger_joints]
    renderer = RigRenderer(model, cfg.camera_names, cfg.width, cfg.height, scene.body_labels(),
                           fast=cfg.fast_render)
    try:
        # settle resting contacts with the hand waiting at its start pose
        demo.reset(data)
        for _ in range(int(round(SETTLE_S / dt))):
            demo.apply(0.0, data)
            mujoco.mj_step(model, data)
        for h in hooks:
            h.on_start(ctx)
        rec = _Recording.empty(len(ctx.rig.cameras), n_frames, cfg.height, cfg.width, len(obj_bodies))
        fxs = [c.fx for c in ctx.rig.cameras.values()]
        for f in range(n_frames):
            t = f / fps
            # Command for time t, then forward dynamics: the recorded state, contacts and
            # forces are exactly those the next physics step integrates from. (Forces from a
            # forward pass with a stale mocap target would include a fictitious weld pull.)
            demo.apply(t, data)
            mujoco.mj_forward(model, data)
            ph = demo.phase
            for k, b in enumerate(obj_bodies):
                rec.obj_poses[f, k] = _pose(data.xpos[b], data.xmat[b])
            pf, pp, pc = pads.pad_forces(data)
            rec.pad_forces[f], rec.pad_poses[f], rec.pad_contact[f] = pf, pp, pc
            rec.hand_pose[f] = _pose(data.xpos[hand], data.xmat[hand])
            rec.opening[f] = float(data.qpos[jadr[0]] + data.qpos[jadr[1]])
            rec.phase[f] = demo.phases.index(ph)
            im, dp, lb = renderer.render(data)
            rec.rgb[:, f], rec.depth[:, f], rec.seg[:, f] = im, dp, lb
            if cfg.sensor_depth.enabled:
                for c in range(len(fxs)):
                    rec.sensor[c, f] = degrade_depth(dp[c], im[c], fxs[c], rngs["sensor"], cfg.sensor_depth)
            if hooks:
                fr = FrameRecord(f, t, ph, rec.obj_poses[f].copy(), pp, pf, pc.copy(), rec.hand_pose[f].copy(),
                                 float(rec.opening[f]), im, dp, lb)
                for h in hooks:
                    h.on_frame(ctx, fr)
            if f < n_frames - 1:
                for s in range(sub):
                    if s > 0:
                        demo.apply(t + s * dt, data)
                    mujoco.mj_step(model, data)
    finally:
        renderer.close()
    return rec


def _write(ep_dir: Path, ctx: EpisodeContext, rec: _Recording, truth_attrs: dict, extra: dict,
           hooks: list, video_rng: np.random.Generator, own_rig: Rig | None = None) -> None:
    """The episode folder, atomically: videos, sensor depth, truth, the hooks' files, meta (and
    the episode's own rig.json when it has one)."""
    cfg, cams = ctx.cfg, ctx.rig.cameras
    with atomic_path(ep_dir) as tmp:
        tmp.mkdir(parents=True)
        if own_rig is not None:
            write_episode_rig(tmp, own_rig)
        video_rgb = rec.rgb
        if cfg.video.rgb_noise_std > 0:
            noise = video_rng.normal(0, cfg.video.rgb_noise_std, rec.rgb.shape)
            video_rgb = np.clip(rec.rgb + noise, 0, 255).astype(np.uint8)
        for c, name in enumerate(cams):
            write_video(tmp / f"{name}.mp4", video_rgb[c], fps=cfg.fps, crf=cfg.video.crf,
                        pix_fmt=cfg.video.pix_fmt)
        if cfg.sensor_depth.enabled:
            write_zarr(tmp / SENSOR_DEPTH_FILE, {"depth": rec.sensor},
                       attrs={"cameras": list(cams), "unit": "mm"}, frame_axes={"depth": 2})
        write_zarr(tmp / TRUTH_DIR / TRUTH_FILE, rec.truth_arrays(), attrs=_jsonable(truth_attrs),
                   frame_axes={"object_poses": 1, "depth": 2, "segmentation": 2, "pad_forces": 1,
                               "pad_poses": 1, "pad_contact": 1, "demonstrator_pose": 1,
                               "gripper_opening": 1, "phase": 1})
        for h in hooks:
            more = h.on_finish(ctx, tmp)
            if more:
                extra.update(more)
        meta = EpisodeMeta(task=ctx.task, fps=float(cfg.fps), n_frames=ctx.n_frames, prompts=ctx.scene.prompts,
                           source="sim", seed=int(ctx.seed), extra=_jsonable(extra))
        write_meta(tmp, meta)


def generate_episode(task: str, index: int, seed: int, out_task_dir: str | os.PathLike,
                     cfg: SimConfig | None = None, hooks: Sequence[HookFactory] = (),
                     gripper: str = "demonstrator", world: str | None = None) -> dict[str, Any]:
    """Simulate, render and write ``<out_task_dir>/episodes/<episode_id(index)>/`` atomically.

    Returns a summary: episode id, n_frames, success (the world's outcome of the final poses),
    seconds, the scene's extra (e.g. weight_sort's weight class)."""
    t_start = time.perf_counter()
    nominal = cfg or SimConfig()
    cfg, look, drawn = randomised(nominal, seed)
    w = world_for(task, world=world)
    scene, model, data, rngs = _build(task, index, seed, cfg, gripper, w, look)
    n_frames = cfg.n_frames(task, w.duration_s)
    obj_bodies = [model.body(o.body).id for o in scene.objects]
    geom_obj = {g: k for k, b in enumerate(obj_bodies) for g in range(model.ngeom) if model.geom_bodyid[g] == b}
    pads = PadForceReader(model, scene.gripper.pad_geoms, scene.gripper.pad_sites, geom_obj)
    demo = w.demonstrator(scene, model, rngs["demo"], cfg.demonstrator, n_frames / cfg.fps, pads)
    cams = rig_cameras(model, data, cfg.camera_names, cfg.width, cfg.height)
    rig = Rig(cameras=cams, T_world_robot_base=np.eye(4))
    objects_attrs = [o.to_attrs() for o in scene.objects]
    ctx = EpisodeContext(task, index, seed, cfg, scene, model, data, rig, n_frames, objects_attrs,
                         rngs["hook"], dict(scene.extra))
    active_hooks = [h() for h in hooks]
    rec = _record(ctx, demo, pads, active_hooks, rngs)

    result = w.outcome(scene, rec.obj_poses[-1], state=(model, data))
    extra = dict(scene.extra)
    extra["demo_success"] = bool(result["success"])
    if drawn:
        extra["randomised"] = drawn
    truth_attrs = {
        "schema": TRUTH_SCHEMA, "cameras": list(cams), "pads": list(PAD_NAMES), "objects": objects_attrs,
        "fps": cfg.fps, "timestep": cfg.timestep, "gripper": scene.gripper.kind,
        "pad_force_convention": PAD_FORCE_CONVENTION, "phases": list(demo.phases),
        "demonstrator_style": demo.style.to_dict(), "events_s": demo.events, "outcome": result,
        "distractors": scene.distractors,
    }
    if not (Path(out_task_dir) / "rig.json").exists():  # a standalone call: make the folder complete
        write_rig(out_task_dir, task_rig(task, nominal, world=w.name) if cfg.randomise.rig else rig)
    own_rig = None
    if cfg.randomise.rig:  # the episode's own cameras; the task's pads
        own_rig = Rig(cameras=cams, tactile_pads=_hook_pads(hooks), T_world_robot_base=np.eye(4))
    _write(Path(out_task_dir) / "episodes" / episode_id(index), ctx, rec, truth_attrs, extra, active_hooks,
           rngs["video"], own_rig)
    return {
        "episode": episode_id(index), "seed": int(seed), "n_frames": n_frames,
        "success": bool(result["success"]), "extra": dict(scene.extra),
        "grip_force_n": getattr(demo.style, "grip_force_n", None), "seconds": time.perf_counter() - t_start,
        "outcome": result,
    }


# ----------------------------------------------------------------------------- a task


def _episode_job(job: tuple) -> dict[str, Any]:
    task, index, seed, task_dir, cfg, hooks, gripper, world = job
    return generate_episode(task, index, seed, task_dir, cfg, hooks, gripper, world)


def generate_task(task: str, n_episodes: int, seed: int = 0, out_root: str | os.PathLike = "data/raw",
                  cfg: SimConfig | None = None, workers: int | None = None,
                  hooks: Sequence[HookFactory] = (), gripper: str = "demonstrator",
                  world: str | None = None, keep: Collection[int] = ()) -> list[dict[str, Any]]:
    """Write ``<out_root>/<task>/rig.json`` and ``episodes/<episode_id(i)>/`` for i < n_episodes
    (seed + i each) with a process pool and a progress bar; returns the per-episode summaries
    of the episodes it simulated. Simulated episodes from an earlier, longer run (ids >=
    n_episodes) are removed; ``keep``: indices whose episode folder is already there and made
    with this world, seed and config (the simulate stage's record says so), left as they are.
    ``world`` names the task's world (default: params.yaml's tasks.<task>.world, else the task's name)."""
    cfg = cfg or SimConfig()
    world = world_for(task, world=world).name  # fails early, naming the worlds there are
    if n_episodes <= 0:
        raise ValueError(f"n_episodes must be positive, got {n_episodes}")
    from pipeline.executor import run_map

    task_dir = Path(out_root) / task
    write_rig(task_dir, task_rig(task, cfg, _hook_pads(hooks), world))
    ep_root = task_dir / "episodes"
    ep_root.mkdir(parents=True, exist_ok=True)
    clean_stale_temporaries(ep_root)
    wanted = {episode_id(i) for i in range(n_episodes)}
    for p in ep_root.iterdir():
        if p.is_dir() and p.name not in wanted and _is_sim_episode(p):
            shutil.rmtree(p)
    jobs = [(task, i, seed + i, str(task_dir), cfg, tuple(hooks), gripper, world) for i in range(n_episodes)
            if i not in keep]
    return run_map(_episode_job, jobs, workers=workers, desc=f"simulate {task}")


def _hook_pads(hooks: Sequence[HookFactory]) -> dict[str, TactilePad]:
    return {name: pad for h in hooks for name, pad in (getattr(h, "tactile_pads", None) or {}).items()}


def _is_sim_episode(p: Path) -> bool:
    try:
        return json.loads((p / "meta.json").read_text()).get("source") == "sim"
    except (OSError, json.JSONDecodeError):
        return False


def sensor_hooks(params_path=None) -> list[HookFactory]:
    """The episode hooks a default rig records with: the tactile pads (tactile_sensor section).

    Demonstrations, `ocra sim demos` and the simulate stage all take their hooks from here, so a
    raw episode carries tactile.zarr whenever `tactile_sensor.enabled` is true.
    """
    from pipeline.config import load_section
    from pipeline.config import params_path as resolve
    from sim.tactile.config import TactileSensorParams
    from sim.tactile.sensor import TactileHookFactory

    params = load_section("tactile_sensor", params_path) if resolve(params_path).is_file() else TactileSensorParams()
    return [TactileHookFactory(params)] if params.enabled else []
