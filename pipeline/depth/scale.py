"""Metric scale for up-to-scale depth backends (VGGT first) from the calibrated rig.

A multi-view network predicts depth and camera poses in its own unit (VGGT normalises the
scene to unit mean point distance, per forward pass). The rig's calibration knows the true
distance between the cameras, so per frame

    scale = calibrated baseline / predicted baseline

and within a group of frames predicted together (one normalisation) the group's scale is the
mean of the frame scales left after rejecting those beyond `mad_k` robust sigmas of the median
(median + MAD: one bad frame cannot move it). A frame whose predicted relative rotation or
baseline direction disagrees with the calibration beyond the thresholds is flagged, warned
about and left out of the estimate: there the network got the geometry wrong, so its baseline
says nothing about scale.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from pipeline.depth.base import DepthError, DepthResult
from pipeline.depth.config import ScaleParams
from pipeline.formats import Rig
from pipeline.geometry.se3 import inverse, rotation_distance_deg

_MAD_TO_SIGMA = 1.4826  # MAD of a Gaussian times this is its standard deviation


class ScaleWarning(UserWarning):
    """Predicted camera geometry disagrees with the calibration on some frames."""


@dataclass
class ScaleEstimate:
    frame_scale: np.ndarray  # (T,) the scale applied to each frame (its group's scale)
    raw_scale: np.ndarray  # (T,) calibrated / predicted baseline per frame (NaN if undefined)
    rotation_err_deg: np.ndarray  # (T,) worst over the non-reference cameras
    direction_err_deg: np.ndarray  # (T,)
    flagged_frames: list[int] = field(default_factory=list)
    reasons: dict[int, str] = field(default_factory=dict)

    @property
    def scale(self) -> float:
        """One number for reports: the median applied scale."""
        return float(np.median(self.frame_scale))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors (..., 3), degrees; NaN where either is ~zero."""
    na, nb = np.linalg.norm(a, axis=-1), np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(a * b, axis=-1) / (na * nb)
        sin = np.linalg.norm(np.cross(a, b), axis=-1) / (na * nb)
    out = np.degrees(np.arctan2(sin, cos))
    return np.where((na > 1e-12) & (nb > 1e-12), out, np.nan)


def estimate_metric_scale(T_cam_world_pred: np.ndarray, T_world_cam_calib: np.ndarray,
                          params: ScaleParams, groups: np.ndarray | None = None) -> ScaleEstimate:
    """Scale per frame from predicted camera-from-world poses.

    T_cam_world_pred: (C, T, 4, 4) predicted, any world; T_world_cam_calib: (C, 4, 4) from the
    rig. Camera 0 is the reference; each other camera's baseline to it votes. groups: (T,)
    ids of frames that share one normalisation (None = all frames share one).
    """
    T_pred = np.asarray(T_cam_world_pred, dtype=np.float64)
    C, T = T_pred.shape[:2]
    if C < 2:
        raise DepthError("metric scale needs at least two calibrated cameras (a known baseline)")
    groups = np.zeros(T, np.int64) if groups is None else np.asarray(groups)
    calib = np.asarray(T_world_cam_calib, dtype=np.float64)
    ratios, rot_err, dir_err = [], [], []
    for c in range(1, C):
        T_c_0_calib = inverse(calib[c]) @ calib[0]  # reference camera coords -> camera c
        T_c_0_pred = T_pred[c] @ inverse(T_pred[0])  # (T, 4, 4), any predicted world cancels
        t_calib, t_pred = T_c_0_calib[:3, 3], T_c_0_pred[:, :3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios.append(np.linalg.norm(t_calib) / np.linalg.norm(t_pred, axis=-1))
        rot_err.append(rotation_distance_deg(T_c_0_pred, T_c_0_calib[None]))
        dir_err.append(_angle_deg(t_pred, t_calib[None]))
    raw = np.nanmedian(np.where(np.isfinite(ratios), ratios, np.nan), axis=0) if C > 2 else ratios[0]
    raw = np.where(np.isfinite(raw), raw, np.nan)
    rot = np.max(rot_err, axis=0)
    dirs = np.nan_to_num(np.max(dir_err, axis=0), nan=180.0)
    reasons: dict[int, str] = {}
    for t in range(T):
        why = []
        if not np.isfinite(raw[t]) or raw[t] <= 0:
            why.append("predicted baseline is zero")
        if rot[t] > params.max_rotation_err_deg:
            why.append(f"relative rotation off by {rot[t]:.1f} deg (> {params.max_rotation_err_deg})")
        if dirs[t] > params.max_direction_err_deg:
            why.append(f"baseline direction off by {dirs[t]:.1f} deg (> {params.max_direction_err_deg})")
        if why:
            reasons[t] = "; ".join(why)
    frame_scale = np.full(T, np.nan)
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        good = [t for t in members if t not in reasons]
        if not good:  # nothing trustworthy: use what there is, every frame stays flagged
            good = [t for t in members if np.isfinite(raw[t]) and raw[t] > 0]
        if not good:
            raise DepthError(f"metric scale: frames {members.tolist()} predict no baseline at all")
        s = raw[good]
        med = np.median(s)
        mad = np.median(np.abs(s - med)) * _MAD_TO_SIGMA
        inlier = np.abs(s - med) <= params.mad_k * mad if mad > 0 else np.ones(len(s), bool)
        for t, ok in zip(good, inlier):
            if not ok and t not in reasons:
                reasons[int(t)] = f"scale {raw[t]:.4g} is a robust outlier (group median {med:.4g})"
        frame_scale[members] = float(np.mean(s[inlier]))
    flagged = sorted(int(t) for t in reasons)
    if flagged:
        shown = "; ".join(f"frame {t}: {reasons[t]}" for t in flagged[:5])
        warnings.warn(f"metric scale: {len(flagged)} of {T} frames disagree with the calibration "
                      f"and were left out ({shown}{' ...' if len(flagged) > 5 else ''})",
                      ScaleWarning, stacklevel=2)
    return ScaleEstimate(frame_scale, raw, rot, dirs, flagged, reasons)


def apply_metric_scale(result: DepthResult, rig: Rig, params: ScaleParams,
                       frame_indices=None) -> DepthResult:
    """Make an up-to-scale result metric (depth and predicted poses); returns the result.

    `up_to_scale` stays True (the backend was), and `scale` records what was applied."""
    if not result.up_to_scale or result.scale is not None:
        return result
    if result.T_cam_world_pred is None:
        raise DepthError("an up-to-scale depth backend must return its predicted camera poses")
    calib = np.stack([rig.cameras[c].T_world_cam for c in result.cameras])
    est = estimate_metric_scale(result.T_cam_world_pred, calib, params, result.scale_groups)
    s = est.frame_scale.astype(np.float32)
    result.depth = (result.depth * s[None, :, None, None]).astype(np.float32)
    T_pred = result.T_cam_world_pred.copy()
    T_pred[..., :3, 3] *= est.frame_scale[None, :, None]
    result.T_cam_world_pred = T_pred
    idx = list(frame_indices) if frame_indices is not None else list(range(len(s)))
    result.flagged_frames = sorted(set(result.flagged_frames) | {idx[t] for t in est.flagged_frames})
    result.scale = est.scale
    result.info["scale"] = {"median": est.scale, "min": float(s.min()), "max": float(s.max()),
                            "rotation_err_deg_median": float(np.median(est.rotation_err_deg)),
                            "direction_err_deg_median": float(np.median(est.direction_err_deg)),
                            "reasons": {str(idx[t]): r for t, r in est.reasons.items()}}
    return result
