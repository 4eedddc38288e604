"""The action and state layouts of the policy, and how to go between them and object poses.

Action (10 values per step t), in world-frame units (metres, newtons):

    [0:3]  translation   relative: p_{t+1} - p_t          absolute: p_{t+1}
    [3:9]  rotation 6D   relative: rot6d(R_{t+1} R_t^T)   absolute: rot6d(R_{t+1})
    [9]    grip force    mean normal force of the left and right pads at t+1

where (R_t, p_t) is T_world_object of the manipulated object at frame t. The relative
rotation is applied about the object's own origin in world axes (R_{t+1} = dR R_t,
p_{t+1} = p_t + dp), so a rotation never shows up as a translation the way the world-frame
delta T_{t+1} T_t^-1 does for an object away from the world origin. The last frame of an
episode has "stay" (zero motion; its own pose in absolute mode), so repeating it past the
end of an episode (the window padding) means "hold still".

State (9 values): [p_t (3), rot6d(R_t) (6)], the object's current pose.

Pure numpy, and the one definition of the layout: the dataset builds its actions with
:func:`actions_from_poses`, the policy and deploy turn a predicted chunk into target object
poses with :func:`actions_to_poses`.
"""

from __future__ import annotations

import numpy as np

from pipeline.geometry.se3 import make_T, matrix_to_rot6d, rot6d_to_matrix

ACTION_DIM = 10
STATE_DIM = 9
TRANSLATION = slice(0, 3)
ROTATION = slice(3, 9)
FORCE = 9
ACTION_NAMES = ("dx", "dy", "dz", "r6_0", "r6_1", "r6_2", "r6_3", "r6_4", "r6_5", "grip_force_n")


def pose_to_state(T_world_object) -> np.ndarray:
    """(..., 4, 4) poses -> (..., 9) states [translation, rot6d]."""
    T = np.asarray(T_world_object, dtype=np.float64)
    return np.concatenate([T[..., :3, 3], matrix_to_rot6d(T[..., :3, :3])], axis=-1)


def state_to_pose(state) -> np.ndarray:
    s = np.asarray(state, dtype=np.float64)
    return make_T(rot6d_to_matrix(s[..., 3:9]), s[..., :3])


def apply_world_delta(T_world_object, d_translation, dR) -> np.ndarray:
    """One relative step: translate by ``d`` in world axes, rotate by ``dR`` (world axes)
    about the object's own origin. Batched on leading dimensions."""
    T = np.asarray(T_world_object, dtype=np.float64)
    R = np.asarray(dR, dtype=np.float64) @ T[..., :3, :3]
    return make_T(R, T[..., :3, 3] + np.asarray(d_translation, dtype=np.float64))


def world_delta(T_now, T_next) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`apply_world_delta`: (d, dR) taking ``T_now`` to ``T_next``."""
    T_now, T_next = np.asarray(T_now, dtype=np.float64), np.asarray(T_next, dtype=np.float64)
    return T_next[..., :3, 3] - T_now[..., :3, 3], T_next[..., :3, :3] @ np.swapaxes(T_now[..., :3, :3], -1, -2)


def actions_from_poses(poses, grip_force, mode: str = "relative") -> np.ndarray:
    """Per-frame actions (T, 10) from an episode's object poses (T, 4, 4) and grip force (T,)."""
    poses = np.asarray(poses, dtype=np.float64)
    force = np.asarray(grip_force, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or force.shape != poses.shape[:1]:
        raise ValueError(f"need poses (T,4,4) and force (T,), got {poses.shape} and {force.shape}")
    nxt = np.concatenate([poses[1:], poses[-1:]])  # the last frame stays where it is
    f_next = np.concatenate([force[1:], force[-1:]])
    if mode == "relative":
        dp, dR = world_delta(poses, nxt)
    elif mode == "absolute":
        dp, dR = nxt[:, :3, 3], nxt[:, :3, :3]
    else:
        raise ValueError(f"unknown action mode {mode!r}; use relative or absolute")
    return np.concatenate([dp, matrix_to_rot6d(dR), f_next[:, None]], axis=-1).astype(np.float32)


def actions_to_poses(T_world_object_now, actions, mode: str = "relative") -> tuple[np.ndarray, np.ndarray]:
    """Target object poses (n, 4, 4) and grip forces (n,) of a predicted chunk (n, 10).

    relative actions are integrated from the current pose; the 6D rotation is re-orthonormalised
    (Gram-Schmidt), so a slightly off prediction still gives a valid rotation.
    """
    a = np.atleast_2d(np.asarray(actions, dtype=np.float64))
    if a.shape[-1] != ACTION_DIM:
        raise ValueError(f"action vectors must have {ACTION_DIM} entries {ACTION_NAMES}, got {a.shape[-1]}")
    # non-finite values pass through: deploy's safety monitor stops on a non-finite target
    T = np.asarray(T_world_object_now, dtype=np.float64)
    R_step = rot6d_to_matrix(a[:, ROTATION])
    if mode == "absolute":
        return make_T(R_step, a[:, TRANSLATION]), a[:, FORCE].copy()
    if mode != "relative":
        raise ValueError(f"unknown action mode {mode!r}; use relative or absolute")
    if T.shape != (4, 4):
        raise ValueError(f"T_world_object_now: expected a (4, 4) transform, got shape {T.shape}")
    out = np.empty((len(a), 4, 4))
    for i in range(len(a)):
        T = out[i] = apply_world_delta(T, a[i, TRANSLATION], R_step[i])
    return out, a[:, FORCE].copy()
