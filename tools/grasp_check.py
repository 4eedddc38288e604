"""Where does the robot's grasp land on the object, and what do the pads then read? Closed loop up to
the grasp only, on a task's val trial scenes: perception, the task's grasp plan, the approach and the
close, as a trial runs them (stages.evaluate.run_trial), then the truth.

    python tools/grasp_check.py --task texture_sort_sensor --trials 6

Per trial: the TCP in the true object frame (mm; x is the fingers' closing axis), and each pad's
normal-load band, its centre off the pad's centre and its spread (mm) over the field's rows, which
is the imprint that `policy.tactile_imprint` reads (ocra_policy/models/tactile_encoder.py).

Why it exists (docs/status.md, stop 44): the sensor twin of Texture Sort failed 17 of 20 test
trials on the hexagon, though it chose the sides right offline. The online cloud misses the far
part of a prism's top face, so the grasp sat 5 mm towards the cameras (2 mm with stereo depth);
the hexagon's 17.3 mm flat then ran off the 24 mm pad, and its band read 4.4-4.6 mm wide against
the demonstrations' 5.0-5.2 (the demonstrator grasps at the true centre). The median here is what
`tasks.<task>.grasp.offset_m` corrects. Reads the truth, so it is a check, never a stage's input.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def band_centres(fields: np.ndarray, cell_mm: float) -> list[float]:
    """Each pad's normal-load centre over the field's rows, off the pad's centre (mm)."""
    n = np.clip(fields[:, 0], 0.0, None).sum(axis=2)  # (pads, rows)
    rows = np.arange(n.shape[1]) * cell_mm
    centre = (n * rows).sum(axis=1) / (n.sum(axis=1) + 1e-12)
    return [round(float(c - rows[-1] / 2), 2) for c in centre]


def grasp_once(task: str, seed: int, policy, force_model, spec, eval_params, deploy_params, sim_cfg) -> dict:
    from ocra_policy.observation import TACTILE
    from sim.robot_env import RobotWorld
    from stages.evaluate import sim_runner

    world = RobotWorld(task, seed, sim_cfg, eval_params.camera_override)
    try:
        runner = sim_runner(world, task, policy, seed, deploy_params, force_model, spec)
        runner.approach_and_grasp()
        T_rel = np.linalg.inv(world.object_poses()[0]) @ world.tcp_pose()
        step = runner.observation_step(runner.observe())
    finally:
        world.close()
    out = {"seed": seed, "tcp_in_object_mm": np.round(T_rel[:3, 3] * 1000, 2).tolist(),
           "yaw_deg": round(float(np.degrees(np.arctan2(T_rel[1, 0], T_rel[0, 0]))), 2)}
    if TACTILE in step:
        import torch

        from ocra_policy.models.tactile_encoder import pad_summary

        cell = policy.config.tactile_cell_mm
        out["band_centre_mm"] = band_centres(step[TACTILE], cell)
        spread = pad_summary(torch.from_numpy(step[TACTILE])[None], cell, imprint=True)[0, :, 3]
        out["band_spread_mm"] = [round(float(v), 2) for v in spread]
    return out


def main() -> None:
    from dataclasses import replace

    from deploy.perception_online import force_model_or_none
    from deploy.policy_files import load_frozen
    from pipeline.config import load_section
    from pipeline.tasks import frozen_dir, task_spec
    from sim.config import load_sim_config
    from stages.evaluate import trial_seeds

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", required=True)
    ap.add_argument("--variant", default="ours")
    ap.add_argument("--trials", type=int, default=6)
    ap.add_argument("--offset-y-mm", type=float, default=None, help="replace the task's grasp offset_m y (mm)")
    ap.add_argument("--json", default=None, help="write the rows here")
    a = ap.parse_args()
    spec = task_spec(a.task)
    if a.offset_y_mm is not None:
        off = list(spec.grasp.offset_m)
        off[1] = a.offset_y_mm / 1000
        spec = replace(spec, grasp=replace(spec.grasp, offset_m=tuple(off)))
    eval_params = load_section("evaluate")
    policy = load_frozen(frozen_dir(a.task) / a.variant)
    force_model = force_model_or_none()
    sim_cfg = load_sim_config(overrides=spec.overrides("simulate") or None)
    rows = [grasp_once(a.task, s, policy, force_model, spec, eval_params, load_section("deploy"), sim_cfg)
            for s in trial_seeds(a.task, eval_params, "val")[: a.trials]]
    for r in rows:
        print(json.dumps(r))
    y = [r["tcp_in_object_mm"][1] for r in rows]
    print(f"{a.task}: grasp offset along the flat (object y) median {np.median(y):+.1f} mm over {len(rows)} grasps")
    if a.json:
        from pipeline.store import write_json_metrics

        write_json_metrics(a.json, {"task": a.task, "grasp_offset_y_mm_median": float(np.median(y)), "rows": rows})


if __name__ == "__main__":
    main()
