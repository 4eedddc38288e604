"""What the simulator records for the truth judge while a trial (or a demonstration) runs.

``TrialRecorder(model, scene, world, log).record(data, t)`` updates a ``sim.judge.TrialLog``
from the current state: the manipulated object's lift and tilt, the largest force between the
gripper's non-pad parts and an object the task is not meant to move, whether both pads carried
the object, how high it was in the air with no pad on it, and (after a carry, away from the
target) how far it fell, and the hardest one pad pressed the object. A world with an
``observe(log, scene, poses, t)`` entry then adds its own series (sim/tasks/sweep.py: the broom
head's height and progress).

The robot's world (sim/robot_env.py) records once per control step; ``sim.demo_judge`` records
a demonstration once per frame with the same code, so the demonstrator and the policy are
judged alike. A world with ``CRUSH_N`` (a fragile object) also has ``watch_grip(data)`` called
after every physics step, so a squeeze between two records still counts.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from sim.judge import LIFTED_M, TrialLog, over_target

DROP_MARGIN_M = 0.02  # out of the pads this far outside the target's footprint: not a set-down


def body_pose(data: mujoco.MjData, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


class TrialRecorder:
    """Fills ``log`` from the state of ``model``'s data; the gripper is ``scene.gripper``."""

    def __init__(self, model: mujoco.MjModel, scene, world, log: TrialLog) -> None:
        self.model, self.scene, self.world, self.log = model, scene, world, log
        sp = scene.gripper
        self.obj_bodies = [model.body(o.body).id for o in scene.objects]
        self.geom_obj = {g: k for k, b in enumerate(self.obj_bodies)
                         for g in range(model.ngeom) if model.geom_bodyid[g] == b}
        self.robot_geoms = {g for g in range(model.ngeom) if model.body(model.geom_bodyid[g]).name in sp.bodies}
        self.pad_geoms = [model.geom(g).id for g in sp.pad_geoms]
        self.movable = {k for k, o in enumerate(scene.objects) if o.name in world.movable_context}
        self._f6 = np.zeros(6)

    def object_poses(self, data: mujoco.MjData) -> np.ndarray:
        return np.stack([body_pose(data, b) for b in self.obj_bodies])

    def grip_n(self, data: mujoco.MjData) -> float:
        """The larger of the two pads' total normal force on the manipulated object."""
        per_pad = dict.fromkeys(self.pad_geoms, 0.0)
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            pad, other = (g1, g2) if g1 in per_pad else (g2, g1)
            if pad in per_pad and self.geom_obj.get(other, -1) == 0:
                mujoco.mj_contactForce(self.model, data, i, self._f6)
                per_pad[pad] += float(abs(self._f6[0]))
        return max(per_pad.values())

    def watch_grip(self, data: mujoco.MjData) -> None:
        """Update the peak grip only (called between records, after physics steps)."""
        self.log.peak_grip_n = max(self.log.peak_grip_n, self.grip_n(data))

    def record(self, data: mujoco.MjData, t: float) -> None:
        poses, lg = self.object_poses(data), self.log
        lg.samples += 1
        lift = float(poses[0][2, 3] - lg.cup_start[2, 3])
        lg.max_lift_m = max(lg.max_lift_m, lift)
        lg.max_tilt_deg = max(lg.max_tilt_deg, math.degrees(math.acos(np.clip(poses[0][2, 2], -1, 1))))
        f6 = np.zeros(6)
        per_pad = dict.fromkeys(self.pad_geoms, 0.0)  # grip_n's sums, in the same pass
        pads_on = set()
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            robot = g1 in self.robot_geoms or g2 in self.robot_geoms
            other = g2 if g1 in self.robot_geoms else g1
            if not robot or other in self.robot_geoms:
                continue
            pad = g1 if g1 in self.pad_geoms else (g2 if g2 in self.pad_geoms else None)
            if pad is not None:
                if self.geom_obj.get(other, -1) == 0:
                    pads_on.add(pad)
                    mujoco.mj_contactForce(self.model, data, i, f6)
                    per_pad[pad] += float(abs(f6[0]))
                continue
            if self.geom_obj.get(other, -1) in self.movable:
                continue  # the task pushes this one
            mujoco.mj_contactForce(self.model, data, i, f6)
            lg.collision_n = max(lg.collision_n, float(abs(f6[0])))
        if pads_on:
            lg.peak_grip_n = max(lg.peak_grip_n, max(per_pad.values()))
        if len(pads_on) == len(self.pad_geoms) and lift > LIFTED_M:
            lg.carried = True
        if not pads_on and lift > LIFTED_M:  # the object is up in the air with no pad on it
            lg.held_then_free_above_m = max(lg.held_then_free_above_m, lift)
            if lg.carried and not over_target(self.scene, poses, DROP_MARGIN_M):
                lg.dropped_above_m = max(lg.dropped_above_m, lift)
        self.world.observe(lg, self.scene, poses, t, state=(self.model, data))
