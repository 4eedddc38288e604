"""Object trajectories for learning: drop the steps registration got wrong, low-pass the rest.

Adjacent-frame ICP on a symmetric, partly seen object leaves two kinds of error in the
cumulative poses: single bad steps (a flipped or slipped registration: tens of degrees or
centimetres in 1/fps s, which a hand-held object never does) and per-step jitter, mostly about
the object's symmetry axis where its shape says nothing. A policy trained on them learns to
predict the jumps and the jitter. `clean_trajectory` replaces each bad step (failed the
quality gate and not recovered, or beyond the physical limits) by holding still, smooths the
relative motion with a centred moving average, and chains the poses again from the first.
"""

from __future__ import annotations

import numpy as np

from pipeline.actions import apply_world_delta, world_delta
from pipeline.geometry.se3 import so3_exp, so3_log


def clean_trajectory(poses, bad_steps=None, max_step_rotation_deg: float = 20.0,
                     max_step_translation_m: float = 0.06, window: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """(cleaned poses (T, 4, 4), which of the T - 1 steps were replaced (bool)).

    `bad_steps` (T - 1,) marks steps known to be wrong (registration's flagged and not
    recovered); `window` (odd, 1 = off) is the moving-average length in steps.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 1:
        raise ValueError(f"poses: expected (T, 4, 4), got {poses.shape}")
    if window < 1 or window % 2 == 0:
        raise ValueError(f"window: expected an odd number >= 1, got {window}")
    n = len(poses) - 1
    if n == 0:
        return poses.copy(), np.zeros(0, bool)
    d, dR = world_delta(poses[:-1], poses[1:])
    w = so3_log(dR)
    replaced = (np.linalg.norm(w, axis=1) > np.radians(max_step_rotation_deg)) | (
        np.linalg.norm(d, axis=1) > max_step_translation_m)
    if bad_steps is not None:
        bad_steps = np.asarray(bad_steps, dtype=bool)
        if bad_steps.shape != (n,):
            raise ValueError(f"bad_steps: expected ({n},) for {n + 1} poses, got {bad_steps.shape}")
        replaced |= bad_steps
    d[replaced], w[replaced] = 0.0, 0.0
    if window > 1:
        d, w = _moving_average(d, window), _moving_average(w, window)
    out = np.empty_like(poses)
    out[0] = poses[0]
    for i in range(n):
        out[i + 1] = apply_world_delta(out[i], d[i], so3_exp(w[i]))
    return out, replaced


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred mean over `window` rows; near the ends over the rows that exist."""
    k = np.ones(window)
    pad = window // 2
    num = np.stack([np.convolve(np.pad(c, pad), k, mode="valid") for c in x.T], axis=1)
    den = np.convolve(np.pad(np.ones(len(x)), pad), k, mode="valid")[:, None]
    return num / den
