"""Object motion -> gripper motion: the policy predicts where the OBJECT goes; this module turns
that into robot TCP targets.

Frames (``T_a_b`` maps b coordinates to a):

- world = the camera rig frame; perception and the policy work here.
- base = the robot base frame; the arm is commanded here. ``T_world_base`` is
  ``rig.json: T_world_robot_base`` (camera-to-robot extrinsics).
- object = the manipulated object's frame, as perception tracks it.
- gripper = the robot's TCP frame (configure the arm's tool frame so that its TCP is the
  gripper frame; the adapters report and command T_base_tcp).

While the object is held rigidly the gripper keeps its pose relative to the object, measured
once at grasp time: ``T_object_gripper = inv(T_world_object) @ T_world_base @ T_base_tcp``.
A predicted object pose then gives the gripper target

    T_base_gripper = inv(T_world_base) @ T_world_object @ T_object_gripper

The action vector's layout and its relative/absolute conventions are defined once, in
pipeline/actions.py; the policy's ``actions_to_poses`` turns a chunk into object poses, and
this module takes it from there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.geometry.se3 import compose, inverse


@dataclass(frozen=True)
class ObjectTarget:
    """One decoded policy step: where the object should be (world) and how hard to grip."""

    T_world_object: np.ndarray
    grip_force_n: float


@dataclass(frozen=True)
class GripperTarget:
    """One step for the robot: the TCP target in the base frame and the grip force setpoint."""

    T_base_tcp: np.ndarray
    grip_force_n: float


def _check_pose(T, name: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4):
        raise ValueError(f"{name}: expected a (..., 4, 4) transform, got shape {T.shape}")
    return T


def measure_grasp_offset(T_world_object, T_base_tcp, T_world_base) -> np.ndarray:
    """``T_object_gripper`` at grasp time, from the perceived object pose (world) and the
    robot's own TCP pose (base)."""
    T_world_base = _check_pose(T_world_base, "T_world_base")
    T_world_gripper = compose(T_world_base, _check_pose(T_base_tcp, "T_base_tcp"))
    return compose(inverse(_check_pose(T_world_object, "T_world_object")), T_world_gripper)


def gripper_pose_in_base(T_world_object, T_object_gripper, T_world_base) -> np.ndarray:
    """``inv(T_world_base) @ T_world_object @ T_object_gripper``; batched on leading dims."""
    T_base_world = inverse(_check_pose(T_world_base, "T_world_base"))
    T_base_object = compose(T_base_world, _check_pose(T_world_object, "T_world_object"))
    return compose(T_base_object, _check_pose(T_object_gripper, "T_object_gripper"))


class ObjectToGripper:
    """Holds the extrinsics and the grasp offset, and maps object targets to gripper targets."""

    def __init__(self, T_world_base, T_object_gripper=None):
        self.T_world_base = _check_pose(T_world_base, "T_world_base").copy()
        self.T_object_gripper = None
        if T_object_gripper is not None:
            self.T_object_gripper = _check_pose(T_object_gripper, "T_object_gripper").copy()

    @property
    def grasped(self) -> bool:
        return self.T_object_gripper is not None

    def forget_grasp(self) -> None:
        """The object was let go: no offset until the next grasp records one."""
        self.T_object_gripper = None

    def record_grasp(self, T_world_object, T_base_tcp) -> np.ndarray:
        """Measure and keep the grasp offset (call once the gripper has closed on the object)."""
        self.T_object_gripper = measure_grasp_offset(T_world_object, T_base_tcp, self.T_world_base)
        return self.T_object_gripper

    def gripper_targets(self, targets: list[ObjectTarget]) -> list[GripperTarget]:
        if self.T_object_gripper is None:
            raise RuntimeError("no grasp offset yet: call record_grasp() after the grasp closes")
        T_og, T_wb = self.T_object_gripper, self.T_world_base
        return [
            GripperTarget(gripper_pose_in_base(t.T_world_object, T_og, T_wb), t.grip_force_n) for t in targets
        ]

    def object_pose_from_tcp(self, T_base_tcp) -> np.ndarray:
        """Where the held object is, if the grasp has not slipped: a cross-check for perception."""
        if self.T_object_gripper is None:
            raise RuntimeError("no grasp offset yet")
        T_world_gripper = compose(self.T_world_base, _check_pose(T_base_tcp, "T_base_tcp"))
        return compose(T_world_gripper, inverse(self.T_object_gripper))


def execution_window(n_obs_steps: int, execute_steps: int, horizon: int) -> slice:
    """Which actions of a predicted chunk to execute now (Diffusion Policy's convention).

    The chunk starts at the FIRST observation step, and action k moves the object from its
    pose at window step k to step k + 1; so the action leaving the current (last observed)
    step is index ``n_obs_steps - 1``, and a receding horizon executes ``execute_steps`` from
    there before re-planning.
    """
    start = n_obs_steps - 1
    if n_obs_steps < 1 or execute_steps < 1 or start + execute_steps > horizon:
        raise ValueError(
            f"cannot execute {execute_steps} actions after {n_obs_steps} observation steps "
            f"from a horizon of {horizon}"
        )
    return slice(start, start + execute_steps)
