"""Truth-free perception quality: what a task's own artifacts say about its rig.

A recorded task has no truth, so its depth, mask and trajectory errors can't be measured. These
figures need none, and each one fails in a way that points at a cause a user can fix:

- `object_depth_valid[cam]`: the share of the manipulated object's mask pixels that got a depth.
  Low when the views overlap little on the object, when stereo can't rectify the pair, or when
  the object is textureless or shiny for the depth backend.
- `object_seen[cam]`: the share of frames in which that view's mask holds the object (at least
  `min_object_pixels` pixels). Low when the prompt or the first-frame box misses it, or when the
  object leaves the view or is hidden most of the time.
- `cross_view_agreement`: the share of one view's object points (its mask x its depth, in the
  world frame) that the rig projects into another view's object mask, over every ordered pair
  of views. Low when the calibration is off (on the default rig, 0.98 drops to 0.91 with cam1
  5 mm off and 0.80 with 1 cm: docs/status.md) or when the depth is grossly wrong.
- `inlier_rmse_mm_median`: the registration's residual on its inliers, median over steps. High
  when depth is noisy on the object or the clouds of adjacent frames don't agree.
- `flagged_step_fraction`: the share of steps whose registration failed its gate (then it was
  re-localised or fell back); `unrecovered_steps` counts those that stayed failed.

The limits are params (`quality`); they are rules of thumb set from the simulated demos, where
truth shows what the figures mean (docs/own-task.md). Simulated tasks get the same figures, so a
user can hold their rig's against the simulator's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config import section


@section("quality")
@dataclass(frozen=True)
class QualityParams:
    min_object_depth_valid: float = 0.5  # per view: mask pixels of the manipulated object with depth
    min_object_seen: float = 0.9  # per view: frames in which its mask holds the object
    min_object_pixels: int = 50  # ... at least this many pixels of it
    min_cross_view_agreement: float = 0.9  # one view's object points landing in another's mask
    cross_view_frame_stride: int = 3  # every k-th frame for that check (it projects every point)
    max_inlier_rmse_mm: float = 3.0  # registration residual, median over steps
    max_flagged_step_fraction: float = 0.1  # steps whose registration failed its gate

    def __post_init__(self) -> None:
        for name in ("min_object_depth_valid", "min_object_seen", "max_flagged_step_fraction",
                     "min_cross_view_agreement"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} is a fraction in [0, 1], got {getattr(self, name)}")
        if self.min_object_pixels < 1 or self.max_inlier_rmse_mm <= 0 or self.cross_view_frame_stride < 1:
            raise ValueError("min_object_pixels and cross_view_frame_stride must be >= 1, max_inlier_rmse_mm > 0")


HINTS = {
    "object_depth_valid": "little depth on the object: check the calibration and that both cameras "
                          "see it; converging or wide pairs need depth.backend vggt or sensor",
    "object_seen": "the mask misses the object in many frames: check masks.prompts (tasks.<task>.prompts) "
                   "and the first frame's boxes (`ocra show episode`), and that the object stays in view",
    "cross_view_agreement": "one view's object points miss the other view's mask: check the extrinsics "
                            "(`ocra calibrate`; a camera bumped after calibrating) and the depth figures",
    "inlier_rmse_mm_median": "the registration's residual is high: the object's depth is noisy or its "
                             "clouds disagree between frames; look at the depth figures first",
    "flagged_step_fraction": "many steps failed the registration gate: see the flagged steps in "
                             "`ocra show episode` and the trajectories stage's fitness per step",
}


def mask_depth_figures(depth: np.ndarray, labels: np.ndarray, cameras: list[str], min_pixels: int) -> dict:
    """Per camera: the share of manipulated-mask pixels with depth, and of frames that see it.

    depth (camera, T, H, W) metres with 0 = invalid; labels (camera, T, H, W), 1 = manipulated."""
    if depth.shape != labels.shape or len(cameras) != depth.shape[0]:
        raise ValueError(f"depth {depth.shape}, labels {labels.shape} and cameras {cameras} disagree; "
                         "re-run depth and masks on the same episode")
    valid, seen = {}, {}
    for c, cam in enumerate(cameras):
        obj = labels[c] == 1
        pixels = obj.sum(axis=(1, 2))
        total = int(pixels.sum())
        with_depth = int(np.count_nonzero(obj & np.isfinite(depth[c]) & (depth[c] > 0)))
        valid[cam] = with_depth / total if total else 0.0
        seen[cam] = float(np.mean(pixels >= min_pixels))
    return {"object_depth_valid": valid, "object_seen": seen}


def cross_view_agreement(depth: np.ndarray, labels: np.ndarray, cameras: dict, frame_stride: int = 3) -> float | None:
    """Share of each view's object points that project into each other view's object mask
    (dilated by a pixel for the mask's own boundary error), pooled over ordered pairs and every
    `frame_stride`-th frame; None with one camera. `cameras`: name -> PinholeCamera, in the
    order of depth's first axis."""
    from scipy.ndimage import binary_dilation

    cams = list(cameras.values())
    if len(cams) < 2:
        return None
    inside = total = 0
    for t in range(0, depth.shape[1], frame_stride):
        masks = [binary_dilation(labels[c, t] == 1) for c in range(len(cams))]
        for a, ca in enumerate(cams):
            pts = ca.depth_to_points(depth[a, t], mask=labels[a, t] == 1, frame="world")
            for b, cb in enumerate(cams):
                if a == b or len(pts) == 0:
                    continue
                uv, z = cb.project(pts)
                u, v = np.rint(uv[:, 0]), np.rint(uv[:, 1])
                ok = (z > 0) & (u >= 0) & (v >= 0) & (u < cb.width) & (v < cb.height)
                inside += int(masks[b][v[ok].astype(int), u[ok].astype(int)].sum())
                total += int(ok.sum())
    return inside / total if total else None


def registration_figures(inlier_rmse: np.ndarray, flagged: np.ndarray, recovered: np.ndarray | None) -> dict:
    """inlier_rmse (T-1,) metres, flagged / recovered (T-1,) bool."""
    flagged = np.asarray(flagged, bool)
    rmse = np.asarray(inlier_rmse, float)
    rmse = rmse[np.isfinite(rmse) & ~flagged]
    return {"inlier_rmse_mm_median": float(1000.0 * np.median(rmse)) if len(rmse) else None,
            "flagged_step_fraction": float(flagged.mean()) if len(flagged) else 0.0,
            "unrecovered_steps": int(np.sum(flagged & ~np.asarray(recovered, bool))) if recovered is not None else None}


def _limit(name: str, params: QualityParams) -> tuple[float, str]:
    return {"object_depth_valid": (params.min_object_depth_valid, ">="),
            "object_seen": (params.min_object_seen, ">="),
            "cross_view_agreement": (params.min_cross_view_agreement, ">="),
            "inlier_rmse_mm_median": (params.max_inlier_rmse_mm, "<="),
            "flagged_step_fraction": (params.max_flagged_step_fraction, "<=")}[name]


def _check(figure: str, value, params: QualityParams, episodes: dict[str, float]) -> dict:
    limit, op = _limit(figure.split("[")[0], params)
    ok = None if value is None else (value >= limit if op == ">=" else value <= limit)
    below = sorted(e for e, v in episodes.items() if v is not None and not (v >= limit if op == ">=" else v <= limit))
    return {"figure": figure, "value": value, "limit": f"{op} {limit:g}", "ok": ok, "episodes_off": below,
            "hint": None if ok in (True, None) else HINTS[figure.split("[")[0]]}


def task_quality(per_episode: dict[str, dict], params: QualityParams) -> dict:
    """The task's figures (means over episodes, the residual's median) and a check per figure,
    naming the episodes that miss its limit."""
    if not per_episode:
        raise ValueError("no episodes to judge")
    eps = sorted(per_episode)
    cams = list(per_episode[eps[0]]["object_depth_valid"])
    figures: dict = {"episodes": len(eps)}
    checks = []
    for key in ("object_depth_valid", "object_seen"):
        figures[key] = {}
        for cam in cams:
            by_ep = {e: per_episode[e][key].get(cam) for e in eps}
            figures[key][cam] = float(np.mean([v for v in by_ep.values() if v is not None]))
            checks.append(_check(f"{key}[{cam}]", figures[key][cam], params, by_ep))
    for key, pool in (("cross_view_agreement", np.mean), ("inlier_rmse_mm_median", np.median),
                      ("flagged_step_fraction", np.mean)):
        by_ep = {e: per_episode[e].get(key) for e in eps}
        vals = [v for v in by_ep.values() if v is not None]
        figures[key] = float(pool(vals)) if vals else None
        checks.append(_check(key, figures[key], params, by_ep))
    unrecovered = [per_episode[e].get("unrecovered_steps") for e in eps]
    figures["unrecovered_steps"] = int(sum(u for u in unrecovered if u is not None))
    figures["checks"] = checks
    figures["ok"] = all(c["ok"] is not False for c in checks)
    return figures


def report_markdown(task: str, figures: dict) -> str:
    """A table a person reads: each figure, its limit, ✔ or ✘, the episodes off and what to do."""
    lines = [f"# {task}: perception quality without truth", "",
             f"{figures['episodes']} episodes; {'every figure is within its limit' if figures['ok'] else 'some figures are off'}"
             " (limits: params.yaml `quality`; what they mean: docs/own-task.md).", "",
             "| figure | value | limit | | episodes off |", "|---|---|---|---|---|"]
    for c in figures["checks"]:
        value = "-" if c["value"] is None else f"{c['value']:.3g}"
        mark = {True: "✔", False: "✘", None: "-"}[c["ok"]]
        off = ", ".join(c["episodes_off"][:8]) + (" …" if len(c["episodes_off"]) > 8 else "")
        lines.append(f"| {c['figure']} | {value} | {c['limit']} | {mark} | {off} |")
    hints = [c for c in figures["checks"] if c["hint"]]
    if hints:
        lines += ["", "What to look at:", ""] + [f"- **{c['figure']}**: {c['hint']}" for c in hints]
    return "\n".join(lines) + "\n"
