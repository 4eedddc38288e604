"""Throughput of the simulator: rendering (the bottleneck) and physics.

``bench_sim(frames)`` renders ``frames`` two-camera frame sets (RGB + z-depth + segmentation,
224x224, fast settings by default) of a stack episode while the scripted demonstrator moves
the hand, and times physics separately. ``python -m ocra.bench.sim`` prints the numbers.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from sim.config import SimConfig  # noqa: E402
from sim.contacts import PadForceReader  # noqa: E402
from sim.render import RigRenderer  # noqa: E402
from sim.scenes import build_scene  # noqa: E402
from sim.tasks import world_for  # noqa: E402


def bench_sim(frames: int = 200, cfg: SimConfig | None = None, task: str = "stack",
              seed: int = 0, quick: bool = False) -> dict[str, float]:
    """Returns frames_per_s (two-camera RGB + depth + segmentation frame sets per second,
    rendering only, wall clock), render_ms_per_frame_pair, render_cpu_ms_per_frame_pair (CPU
    time of all threads: meaningful on a busy machine), physics_steps_per_s,
    episode_frames_per_s (physics + rendering of a recorded episode, no encoding) and the
    setup. ``quick`` (``ocra bench sim --quick``): 40 frames, a smoke run."""
    if quick:
        frames = min(frames, 40)
    cfg = cfg or SimConfig()
    world = world_for(task)
    scene = build_scene(task, np.random.default_rng(seed), cfg, world=world.name)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    model.opt.timestep = cfg.timestep
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    pads = PadForceReader(model, scene.gripper.pad_geoms, scene.gripper.pad_sites)
    duration = frames / cfg.fps
    demo = world.demonstrator(scene, model, np.random.default_rng(seed), cfg.demonstrator, duration, pads)
    demo.reset(data)

    # physics alone: one demonstration's worth of steps, with the demonstrator in the loop
    n_steps = frames * cfg.substeps
    t0 = time.perf_counter()
    for i in range(n_steps):
        demo.apply(i * cfg.timestep, data)
        mujoco.mj_step(model, data)
    physics_s = time.perf_counter() - t0

    renderer = RigRenderer(model, cfg.camera_names, cfg.width, cfg.height, scene.body_labels(),
                           fast=cfg.fast_render)
    try:
        renderer.render(data)  # warm-up (shader compile, texture upload)
        # rendering alone, over the states of a replayed episode
        mujoco.mj_resetData(model, data)
        mujoco.mj_forward(model, data)
        demo2 = world.demonstrator(scene, model, np.random.default_rng(seed), cfg.demonstrator, duration, pads)
        demo2.reset(data)
        render_s = render_cpu = 0.0
        t_ep = time.perf_counter()
        for f in range(frames):
            for s in range(cfg.substeps):
                demo2.apply((f * cfg.substeps + s) * cfg.timestep, data)
                mujoco.mj_step(model, data)
            mujoco.mj_forward(model, data)
            t1, c1 = time.perf_counter(), time.process_time()
            renderer.render(data)
            render_s += time.perf_counter() - t1
            render_cpu += time.process_time() - c1
        episode_s = time.perf_counter() - t_ep
    finally:
        renderer.close()
    return {
        "frames_per_s": frames / render_s,
        "render_ms_per_frame_pair": 1000.0 * render_s / frames,
        "render_cpu_ms_per_frame_pair": 1000.0 * render_cpu / frames,  # all threads; load-proof
        "physics_steps_per_s": n_steps / physics_s,
        "episode_frames_per_s": frames / episode_s,
        "frames": frames,
        "cameras": len(cfg.cameras),
        "width": cfg.width,
        "height": cfg.height,
        "fast_render": int(cfg.fast_render),
        "timestep": cfg.timestep,
        "cpu_count": os.cpu_count() or 0,
        "load_average_1min": os.getloadavg()[0],
    }


def main() -> None:  # pragma: no cover - manual tool
    import json
    import sys

    frames = int(sys.argv[1]) if len(sys.argv) > 1 else 200
    print(json.dumps(bench_sim(frames), indent=2))


if __name__ == "__main__":  # pragma: no cover
    main()
