"""Mirror augmentation: a training window reflected through the world's x = 0 plane.

For a task whose layouts are symmetric about x = 0 (Stack: the cup and the box are drawn from
x-symmetric ranges, and the two cameras are each other's mirror image), the mirrored window is
another valid demonstration: the cup carried from right to left onto the box is now carried
from left to right. Twelve demonstrations can fall unevenly (the default Stack demos: 10 of 12
carry the cup leftwards), and the policy then fails the other way round; the mirrored copies
give every layout its twin. Every variant takes it alike (`train.mirror_x`); not for a task
whose goal sits on a fixed side (Weight Sort's trays): there the mirror would teach the wrong side.

What the reflection M = diag(-1, 1, 1) does to each input:

- Points and translations: x -> -x. A rotation: R -> M R M (a proper rotation again); in the 6D
  layout [c0, c1] (the first two columns of R) c0 -> (c0x, -c0y, -c0z), c1 -> (-c1x, c1y, c1z);
  a relative action's rotation dR = R_{t+1} R_t^T transforms the same way. The grip force is
  kept (both pads pressed alike).
- Images: the reflected scene seen by camera b equals camera a's image flipped left-right when
  b's pose is a's reflected one with its image x axis reversed (T_world_b = M T_world_a F,
  F = diag(-1, 1, 1) in the camera frame) and the intrinsics match. `mirror_camera_pairs` finds
  each camera's twin in the rig (the default rig: cam0 at x = -0.1 and cam1 at x = +0.1 m, looking
  alike), and the mirrored window's cam_b image is cam_a's, flipped.
- Touch: the hand frame's x is the closing axis (left finger at -x), its z up. Reflected, the
  left finger becomes the right one, so the pads swap. In a pad's frame (z: its normal toward
  the object, x: along the finger to the tip, y = z x x) the reflected right pad's axes are
  (M x_L, -M y_L, M z_L) of the left pad's: normal and shear_x (along the finger) are kept,
  shear_y (across the finger) changes sign, and the field's rows (pad y) run the other way.
  A carried weight's shear (along the finger, gravity) is kept, as it must be.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from ocra_policy.observation import ACTION, IMAGE_PREFIX, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, TACTILE_FEATURES

# cached frozen-ViT features of the mirrored force fields, in place of TACTILE_FEATURES for
# mirrored windows (training only; mirror_x consumes it)
TACTILE_FEATURES_MIRRORED = "observation.tactile_features_mirrored"

# x -> -x for translations; R -> M R M on the 6D rotation's two columns
POSE_SIGN = (-1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, 1.0, 1.0)
SIGNS = {
    POINT_CLOUD: (-1.0, 1.0, 1.0, 1.0),  # xyz + label
    SCENE_CLOUD: (-1.0, 1.0, 1.0),
    STATE: POSE_SIGN,
    ACTION: (*POSE_SIGN, 1.0),  # + grip force
}
_M = np.diag([-1.0, 1.0, 1.0])
_SHEAR_Y = 2  # force-field channel (normal, shear_x, shear_y)


def mirror_x(batch: Mapping[str, torch.Tensor], rows: torch.Tensor,
             camera_pairs: Mapping[str, str] | None = None) -> dict[str, torch.Tensor]:
    """The batch with the windows where `rows` (B,) bool is True reflected through x = 0.

    `camera_pairs` maps each camera to its mirror twin (`mirror_camera_pairs`); needed when the
    batch has images."""
    out = dict(batch)
    mirrored_features = out.pop(TACTILE_FEATURES_MIRRORED, None)
    if not bool(rows.any()):
        return out
    for key, sign in SIGNS.items():
        if key not in batch:
            continue
        x = batch[key]
        if x.shape[-1] != len(sign):
            raise ValueError(f"mirror_x: '{key}' has {x.shape[-1]} features per row, expected {len(sign)}")
        out[key] = _where(rows, x * torch.tensor(sign, dtype=x.dtype), x)
    images = [k for k in batch if k.startswith(IMAGE_PREFIX)]
    if images:
        if camera_pairs is None:
            raise ValueError("mirror_x: the batch has images: pass camera_pairs (mirror_camera_pairs(rig))")
        for key in images:
            twin = IMAGE_PREFIX + camera_pairs[key[len(IMAGE_PREFIX):]]
            if twin not in batch:
                raise ValueError(f"mirror_x: {key}'s mirror twin {twin} is not in the batch")
            out[key] = _where(rows, batch[twin].flip(-2), batch[key])  # (B, S, H, W, 3): flip W
    if TACTILE in batch:
        out[TACTILE] = _where(rows, mirror_force_fields(batch[TACTILE]), batch[TACTILE])
    if TACTILE_FEATURES in batch:
        if mirrored_features is None:
            raise ValueError(f"mirror_x: cached tactile features need their mirrored twin '{TACTILE_FEATURES_MIRRORED}' "
                             "(the features of mirror_force_fields(fields))")
        out[TACTILE_FEATURES] = _where(rows, mirrored_features, batch[TACTILE_FEATURES])
    return out


def mirror_force_fields(fields: torch.Tensor) -> torch.Tensor:
    """(..., pads=[left, right], 3, h, w) force fields -> those of the reflected grasp: the pads
    swapped, each field's rows reversed and its shear_y negated (module docstring)."""
    if fields.ndim < 4 or fields.shape[-4] != 2 or fields.shape[-3] != 3:
        raise ValueError(f"mirror_force_fields: expected (..., 2 pads, 3, h, w), got {tuple(fields.shape)}")
    out = fields.flip(-4).flip(-2).clone()
    out[..., _SHEAR_Y, :, :] = -out[..., _SHEAR_Y, :, :]
    return out


def mirror_camera_pairs(rig, cameras=None, pos_tol_m: float = 0.005, rot_tol_deg: float = 1.0,
                        px_tol: float = 1.5) -> dict[str, str]:
    """Each camera's mirror twin under the reflection through x = 0 (itself if it sits on the
    plane, looking along it). Raises naming a camera that has none: its images can't be mirrored."""
    names = list(cameras or rig.camera_names)
    flip = np.diag([-1.0, 1.0, 1.0])
    pairs = {}
    for a in names:
        ca = rig.cameras[a]
        R_twin, t_twin = _M @ ca.T_world_cam[:3, :3] @ flip, _M @ ca.T_world_cam[:3, 3]
        for b in [a] + [n for n in names if n != a]:
            cb = rig.cameras[b]
            dR = R_twin.T @ cb.T_world_cam[:3, :3]
            angle = np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
            K_twin = ca.K.copy()
            K_twin[0, 2] = ca.width - 1 - ca.K[0, 2]  # the principal point, flipped
            if ((ca.width, ca.height) == (cb.width, cb.height) and angle <= rot_tol_deg
                    and np.linalg.norm(cb.T_world_cam[:3, 3] - t_twin) <= pos_tol_m
                    and np.max(np.abs(cb.K - K_twin)) <= max(px_tol, 0.01 * ca.K[0, 0])):
                pairs[a] = b
                break
        else:
            raise ValueError(
                f"mirror_x: camera {a} has no mirror twin in the rig (no camera at its pose reflected through "
                f"x = 0 within {pos_tol_m * 1000:.0f} mm / {rot_tol_deg:g} deg with the same intrinsics): its images "
                "can't be mirrored; set train.mirror_x to 0 for this task")
    return pairs


def _where(rows: torch.Tensor, mirrored: torch.Tensor, original: torch.Tensor) -> torch.Tensor:
    return torch.where(rows.view(-1, *[1] * (original.ndim - 1)), mirrored, original)
