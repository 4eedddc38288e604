"""Truth judging of a trial: shared pieces a task world's ``judge`` is made of.

The paper's classes: a *process failure* is no coherent trajectory (a safety stop, a collision,
a drop during the carry, a stall); an *outcome failure* is a trajectory that completes (the
robot released the object) but ends wrong (tipped, off the target, on the wrong target). A
*success* needs the object where the task wants it AND the robot's release of it.

``TrialLog`` is what the simulated robot world records every control step (sim/robot_env.py);
``Trial`` is everything a judge sees once the trial ends. ``resting_on`` checks the end pose of
a pick-and-place; ``judge_pick_place`` is the judge Stack and Weight Sort use;
``tool_start_failure`` the first rules of the hand-held tools' judges (Scoop, Pour).

Rules of ``judge_pick_place``, in order:

1. a safety stop (the runner's ``stop_reason``) -> process failure;
2. the gripper's non-pad parts pressed an object with > ``COLLISION_N``, or a context object
   the task is not meant to move (the world's ``MOVABLE_CONTEXT``) moved > ``CONTEXT_MOVED_M``
   -> process failure (collision);
3. the object fell during the carry: it had been carried (both pads on it, lifted) and then,
   out of the pads, fell from > ``DROP_HEIGHT_M`` while away from the target's footprint ->
   process failure (drop). Falling onto the target after the pads opened is a release, and how
   the object ends there is judged by 5;
4. never lifted, still held at the end, or the loop ended without a release -> process failure
   (stall);
5. released: on the target upright -> success; else tipped, on the wrong target, or off the
   target (on the target but off-centre, i.e. overhanging its edge, counts here) -> outcome
   failure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

COLLISION_N = 40.0  # force between the gripper's body (not its pads) and an object
CONTEXT_MOVED_M = 0.03  # a context object pushed this far was hit
DROP_HEIGHT_M = 0.04  # a fall from this far above its start is a drop
LIFTED_M = 0.02  # above its start: off the table
UPRIGHT_DEG = 10.0  # a placed object tilted more than this is tipped
GAP_M = 0.005  # the object's bottom within this of the target's top: resting on it


@dataclass
class TrialLog:
    """What the simulator records for the judge (truth; never handed to the runner)."""

    cup_start: np.ndarray  # T_world_object of the manipulated object at the start
    context_start: np.ndarray  # (n_context, 4, 4)
    max_lift_m: float = 0.0
    max_tilt_deg: float = 0.0
    collision_n: float = 0.0  # largest force between the gripper's non-pad parts and any object
    held_then_free_above_m: float = 0.0  # highest the object was in the air with no pad on it
    carried: bool = False  # both pads held the object while it was lifted
    dropped_above_m: float = 0.0  # highest it fell from after being carried, away from the target
    peak_grip_n: float = 0.0  # the hardest one pad pressed the object (every step; every physics step
    # in a world with CRUSH_N, sim/trial_recorder.py)
    samples: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Trial:
    """A finished trial as the judge sees it."""

    scene: Any  # sim.scenes.Scene
    final_poses: np.ndarray  # (n_objects, 4, 4) T_world_object in scene.objects order
    log: TrialLog
    stop_reason: str | None  # the runner's safety stop, None when it ran to its end
    completed: bool  # the runner's loop finished its motion
    released: bool  # the runner opened the gripper on the object
    still_held: bool  # a pad touches the manipulated object at the end
    movable_context: tuple[str, ...] = ()  # context objects the task is meant to move
    picks: int = 1  # the picks the run was to make (a demonstration: one; tasks.<task>.picks)


def footprint_local(scene, poses: np.ndarray, target: str) -> tuple[np.ndarray, np.ndarray]:
    """The manipulated object's centre in the target's frame, and the target's half extents (a
    round target, e.g. Scoop's ball: its bounding box's)."""
    k_t = [o.name for o in scene.objects].index(target)
    T_obj, T_tgt = poses[0], poses[k_t]
    local = T_tgt[:3, :3].T @ (T_obj[:3, 3] - T_tgt[:3, 3])
    shape = scene.objects[k_t].shape
    if "half_extents" in shape:
        return local, np.asarray(shape["half_extents"])
    r = float(shape["radius"])
    return local, np.array([r, r, float(shape.get("half_height", r))])


def over_target(scene, poses: np.ndarray, margin_m: float = 0.0) -> bool:
    """Whether the manipulated object's centre is above the target's footprint (+ margin)."""
    local, half = footprint_local(scene, poses, scene.place_on)
    return bool(np.all(np.abs(local[:2]) <= half[:2] + margin_m))


def resting_on(scene, poses: np.ndarray, target: str | None = None) -> dict[str, Any]:
    """Did the manipulated object end upright, resting on ``target`` (default the scene's),
    its centre inside the target's footprint?"""
    target = target or scene.place_on
    obj = scene.manipulated
    local, half = footprint_local(scene, poses, target)
    inside = bool(np.all(np.abs(local[:2]) <= half[:2]))
    gap = float(local[2] - half[2] - obj.top_z_offset)  # object bottom above target top
    tilt = float(np.degrees(np.arccos(np.clip(poses[0][2, 2], -1, 1))))
    ok = inside and abs(gap) < GAP_M and tilt < UPRIGHT_DEG
    return {"success": ok, "inside": inside, "bottom_gap_m": gap, "tilt_deg": tilt,
            "target": target, "offset_xy_m": [float(local[0]), float(local[1])]}


def context_moved(trial: Trial) -> float:
    """How far the context objects the task is not meant to move moved (max, metres)."""
    names = [o.name for o in trial.scene.objects[1:]]
    moved = np.linalg.norm(trial.final_poses[1:, :3, 3] - trial.log.context_start[:, :3, 3], axis=1)
    fixed = [m for n, m in zip(names, moved) if n not in trial.movable_context]
    return float(max(fixed, default=0.0))


def process_failure(trial: Trial, moved_m: float) -> str | None:
    """The reason the trial had no coherent trajectory (rules 1-3 above), else None."""
    lg = trial.log
    if trial.stop_reason:
        return f"safety stop: {trial.stop_reason}"
    if lg.collision_n > COLLISION_N or moved_m > CONTEXT_MOVED_M:
        return f"collision (gripper force {lg.collision_n:.0f} N, context moved {moved_m * 1000:.0f} mm)"
    if lg.dropped_above_m > DROP_HEIGHT_M:
        return f"drop: the object fell from {lg.dropped_above_m * 100:.0f} cm during the carry"
    return None


def tool_start_failure(trial: Trial, tool: str) -> str | None:
    """The reason a hand-held tool's trial (Scoop, Pour) never got going: a safety stop, a
    collision (the gripper's non-pad parts pressing an object), or ``tool`` never carried; else
    None."""
    lg = trial.log
    if trial.stop_reason:
        return f"safety stop: {trial.stop_reason}"
    if lg.collision_n > COLLISION_N:
        return f"collision (gripper force {lg.collision_n:.0f} N)"
    if not lg.carried:
        return f"stall: the {tool} was never picked up"
    return None


def judge_pick_place(trial: Trial) -> dict[str, Any]:
    """Stack's and Weight Sort's judge: the object carried onto the scene's target and left
    there upright (rules in the module docstring)."""
    lg, scene, final = trial.log, trial.scene, trial.final_poses
    placed = resting_on(scene, final)
    moved = context_moved(trial)
    info = {"placed": placed, "max_lift_m": lg.max_lift_m, "max_tilt_deg": lg.max_tilt_deg,
            "collision_n": lg.collision_n, "context_moved_m": moved, "fell_from_m": lg.dropped_above_m,
            "carried": lg.carried, "stop_reason": trial.stop_reason, "completed": trial.completed,
            "released": trial.released, "still_held": trial.still_held}

    def out(outcome: str, reason: str) -> dict[str, Any]:
        return {"outcome": outcome, "reason": reason, **info}

    reason = process_failure(trial, moved)
    if reason:
        return out("process_failure", reason)
    if lg.max_lift_m < LIFTED_M and not placed["success"]:
        return out("process_failure", "stall: the object was never lifted")
    if trial.still_held or not trial.released:
        where = "on target" if placed["success"] else "not on target"
        return out("process_failure", f"stall: the robot never released the object ({where}, "
                                      f"{'still held' if trial.still_held else 'not held'} at the end)")
    if placed["success"]:
        return out("success", f"upright on the {placed['target']}")
    if placed["tilt_deg"] >= UPRIGHT_DEG:
        where = "on" if placed["inside"] else "off"
        return out("outcome_failure", f"ended tipped over ({placed['tilt_deg']:.0f} deg), {where} the "
                                      f"{placed['target']}")
    wrong = [o.name for o in scene.objects[1:] if o.name != placed["target"] and "half_extents" in o.shape
             and resting_on(scene, final, o.name)["success"]]  # the other surfaces it could sit on
    if wrong:
        return out("outcome_failure", f"ended on the wrong target ({wrong[0]}, not the {placed['target']})")
    offset = np.round(np.array(placed["offset_xy_m"]) * 1000).tolist()
    return out("outcome_failure", f"ended off the {placed['target']} (offset {offset} mm, bottom "
                                  f"{placed['bottom_gap_m'] * 1000:.0f} mm above its top)")
