"""Judge the scripted demonstrator with its task world's truth judge, the way a robot trial is
judged: does the demonstration itself do the task?

``judge_demonstration(task, index, seed)`` builds episode ``index``'s scene exactly as the
simulate stage does (sim/demos.py, same seeds and settle), runs the demonstrator's physics
without rendering, records a ``TrialLog`` every frame with the robot trials' recorder
(sim/trial_recorder.py) and hands the world's ``judge`` the finished ``Trial``: the motion
completed, released when no pad touches the object at the end.

    python -m sim.demo_judge sweep --episodes 10 --seed 2000     # JSON summary on stdout
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import mujoco
import numpy as np

from sim.config import SimConfig
from sim.contacts import PadForceReader
from sim.demos import SETTLE_S, _build
from sim.randomise import randomised
from sim.judge import Trial, TrialLog
from sim.tasks import world_for
from sim.trial_recorder import TrialRecorder


def judge_demonstration(task: str, index: int, seed: int, cfg: SimConfig | None = None,
                        world: str | None = None, keep_log: bool = False) -> dict[str, Any]:
    """The world's judge on demonstration ``index`` (seed ``seed``), plus its ``seed``
    (``keep_log``: and the world's own series, ``log_extra``, e.g. Pour's water per frame)."""
    cfg, look, _ = randomised(cfg or SimConfig(), seed)  # the scene the simulate stage records
    w = world_for(task, world=world)
    scene, model, data, rngs = _build(task, index, seed, cfg, "demonstrator", w, look)
    n_frames = cfg.n_frames(task, w.duration_s)
    recorder = TrialRecorder(model, scene, w, TrialLog(cup_start=np.eye(4), context_start=np.zeros((0, 4, 4))))
    pads = PadForceReader(model, scene.gripper.pad_geoms, scene.gripper.pad_sites, recorder.geom_obj)
    demo = w.demonstrator(scene, model, rngs["demo"], cfg.demonstrator, n_frames / cfg.fps, pads)
    dt, sub = cfg.timestep, cfg.substeps
    demo.reset(data)
    for _ in range(int(round(SETTLE_S / dt))):  # as sim.demos._record: settle with the hand waiting
        demo.apply(0.0, data)
        mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    poses = recorder.object_poses(data)
    recorder.log.cup_start, recorder.log.context_start = poses[0].copy(), poses[1:].copy()
    for f in range(n_frames):
        t = f / cfg.fps
        demo.apply(t, data)
        mujoco.mj_forward(model, data)
        recorder.record(data, t)
        if f < n_frames - 1:
            for s in range(sub):
                if s > 0:
                    demo.apply(t + s * dt, data)
                mujoco.mj_step(model, data)
                if w.crush_n is not None:  # as sim/robot_env.py: every physics step's grip counts
                    recorder.watch_grip(data)
    _, pad_obj = pads.world_forces(data)
    held = bool(np.any(pad_obj == 0))
    trial = Trial(scene=scene, final_poses=recorder.object_poses(data), log=recorder.log, stop_reason=None,
                  completed=True, released=not held, still_held=held, movable_context=w.movable_context)
    out = {"seed": int(seed), **w.judge(trial)}
    return {**out, "log_extra": recorder.log.extra} if keep_log else out


def summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    outcomes = [r["outcome"] for r in results]
    return {"episodes": len(results), "success": outcomes.count("success"),
            "process_failure": outcomes.count("process_failure"),
            "outcome_failure": outcomes.count("outcome_failure"),
            "success_rate": outcomes.count("success") / max(len(results), 1),
            "failures": [{"seed": r["seed"], "outcome": r["outcome"], "reason": r["reason"]}
                         for r in results if r["outcome"] != "success"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("task")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0, help="episode i uses seed + i (as the simulate stage)")
    ap.add_argument("--world", default=None)
    args = ap.parse_args(argv)
    results = [judge_demonstration(args.task, i, args.seed + i, world=args.world) for i in range(args.episodes)]
    json.dump(summary(results), sys.stdout, indent=1, default=float)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
