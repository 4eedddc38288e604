"""Object trajectories for learning: bridge the steps registration got wrong, tie the
translation to the seen object, low-pass the rest.

Adjacent-frame ICP on a symmetric, partly seen object leaves three kinds of error in the
cumulative poses: single bad steps (a flipped or slipped registration: tens of degrees or
centimetres in 1/fps s, which a hand-held object never does), drift (every later pose carries
each step's error; one bad step at a fast lift shifts the rest of the episode by centimetres)
and per-step jitter, mostly about the object's symmetry axis where its shape says nothing. A
policy trained on them learns to predict the jumps and the jitter and lands short of the goal.

`clean_trajectory`:
1. a bad step (failed the quality gate and not recovered, or beyond the physical limits) is
   replaced by the mean translation of the nearest good steps before and after it (the object
   was moving; holding it still would lose that motion for the rest of the episode) and no
   rotation;
2. with the clouds' centroids, the translation is anchored to them (`anchor_to_centroids`):
   the centroid of what is seen never drifts but shifts with occlusion (up to ~1.5 cm while a
   hand covers part of the object), so only its low frequencies correct the chain;
3. the relative motion is smoothed with a centred moving average and the poses are chained
   again from the first.
"""

from __future__ import annotations

import numpy as np

from pipeline.actions import apply_world_delta, world_delta
from pipeline.geometry.se3 import so3_exp, so3_log


def clean_trajectory(poses, bad_steps=None, max_step_rotation_deg: float = 20.0,
                     max_step_translation_m: float = 0.06, window: int = 5, centroids=None,
                     anchor_window: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(cleaned poses (T, 4, 4), which of the T - 1 steps were replaced (bool)).

    `bad_steps` (T - 1,) marks steps known to be wrong (registration's flagged and not
    recovered); `window` (odd, 1 = off) is the moving-average length in steps; `centroids`
    (T, 3) are the object cloud's centroids (NaN where unseen), used with `anchor_window` > 0.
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
    d, w = _bridge(d, replaced), np.where(replaced[:, None], 0.0, w)
    if centroids is not None and anchor_window > 0:
        chained = _chain(poses[0], d, w)
        chained = anchor_to_centroids(chained, centroids, anchor_window)
        d, dR = world_delta(chained[:-1], chained[1:])
        w = so3_log(dR)
    if window > 1:
        d, w = _moving_average(d, window), _moving_average(w, window)
    return _chain(poses[0], d, w), replaced


def anchor_to_centroids(poses: np.ndarray, centroids, window: int) -> np.ndarray:
    """`poses` with their translation pulled toward `centroids` (T, 3) at low frequency:
    t + moving_average(centroid - t, window), shifted so the first seen frame keeps its pose
    (the object frame sits at the first centroid). Unseen frames (NaN) take the correction
    interpolated from their neighbours."""
    centroids = np.asarray(centroids, dtype=np.float64)
    if centroids.shape != (len(poses), 3):
        raise ValueError(f"centroids: expected ({len(poses)}, 3), got {centroids.shape}")
    if window < 1:
        raise ValueError(f"anchor window: expected frames >= 1, got {window}")
    seen = np.isfinite(centroids).all(axis=1)
    if not seen.any():
        return poses.copy()
    offset = centroids - poses[:, :3, 3]
    frames = np.arange(len(poses))
    for k in range(3):
        offset[~seen, k] = np.interp(frames[~seen], frames[seen], offset[seen, k])
    pad = window // 2
    padded = np.pad(offset, ((pad, window - 1 - pad), (0, 0)), mode="edge")
    kernel = np.ones(window) / window
    smooth = np.stack([np.convolve(padded[:, k], kernel, mode="valid") for k in range(3)], axis=1)
    out = poses.copy()
    out[:, :3, 3] += smooth - smooth[int(np.argmax(seen))]
    return out


def _bridge(d: np.ndarray, replaced: np.ndarray) -> np.ndarray:
    """Translations with each replaced step set to the mean of the nearest kept steps."""
    d = d.copy()
    kept = np.flatnonzero(~replaced)
    for i in np.flatnonzero(replaced):
        j = np.searchsorted(kept, i)
        near = [d[kept[k]] for k in (j - 1, j) if 0 <= k < len(kept)]
        d[i] = np.mean(near, axis=0) if near else 0.0
    return d


def _chain(T0: np.ndarray, d: np.ndarray, w: np.ndarray) -> np.ndarray:
    out = np.empty((len(d) + 1, 4, 4))
    out[0] = T0
    for i in range(len(d)):
        out[i + 1] = apply_world_delta(out[i], d[i], so3_exp(w[i]))
    return out


def _moving_average(x: np.ndarray, window: int) -> np.ndarray:
    """Centred mean over `window` rows; near the ends over the rows that exist."""
    k = np.ones(window)
    pad = window // 2
    num = np.stack([np.convolve(np.pad(c, pad), k, mode="valid") for c in x.T], axis=1)
    den = np.convolve(np.pad(np.ones(len(x)), pad), k, mode="valid")[:, None]
    return num / den
