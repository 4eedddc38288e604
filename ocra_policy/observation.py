"""Observation keys (LeRobot naming) and the preprocessing shared by the dataset and the policy.

One observation step, as the dataset stores it and `DiffusionPolicy.predict` takes it
(a window stacks `n_obs_steps` of these on a leading axis, oldest first):

    observation.point_cloud     (N, 4) float32  object cloud: world xyz (m) + label (1 manipulated, 2.. context)
    observation.scene_cloud     (M, 3) float32  scene cloud without masks (DP w/o OC baseline)
    observation.images.<cam>    (H, W, 3) uint8 RGB; resized to the policy's image_size if needed
    observation.tactile         (pads, 3, h, w) float32 force field per pad (left, right),
                                channels (normal, shear_x, shear_y), newtons per cell
    observation.state           (9,) float32    object pose: translation + 6D rotation (pipeline.actions)

Resizing lives here so training frames and deployment frames go through the same code.
"""

from __future__ import annotations

import numpy as np

POINT_CLOUD = "observation.point_cloud"
SCENE_CLOUD = "observation.scene_cloud"
IMAGE_PREFIX = "observation.images."
TACTILE = "observation.tactile"
STATE = "observation.state"
ACTION = "action"
# cached outputs of a frozen tactile ViT, used in place of TACTILE during training
TACTILE_FEATURES = "observation.tactile_features"
# the object's motion between consecutive observation steps, derived from STATE inside the
# policy (same layout as a relative action without the force); only its statistics are stored
MOTION = "observation.motion"
# each pad's total (normal, shear_x, shear_y) force in newtons, summed from TACTILE inside the
# policy; only its statistics are stored (the carried weight shows in the shear totals)
TACTILE_TOTALS = "observation.tactile_totals"


def image_key(camera: str) -> str:
    return IMAGE_PREFIX + camera


def resize_rgb(frames: np.ndarray, size: int) -> np.ndarray:
    """(..., H, W, 3) uint8 -> (..., size, size, 3) uint8 by area averaging (no aliasing)."""
    import cv2

    frames = np.asarray(frames)
    if frames.shape[-3:-1] == (size, size):
        return frames.astype(np.uint8, copy=False)
    lead = frames.shape[:-3]
    flat = frames.reshape((-1,) + frames.shape[-3:])
    out = np.stack([cv2.resize(f, (size, size), interpolation=cv2.INTER_AREA) for f in flat])
    return out.reshape(lead + (size, size, 3)).astype(np.uint8)
