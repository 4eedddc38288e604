"""The pipeline's perception backends run online, one frame at a time, for the deploy runner.

    perc = OnlinePerception(rig, prompts)                 # depth/masks/clouds params: params.yaml
    frame = perc.step({"cam0": rgb0, "cam1": rgb1})       # PerceivedFrame
    tac = OnlineTactile(force_model, cell_px)             # None model: the runner falls back
    field = tac.step("left", tactile_image)               # (3, h, w) N per cell

Depth: ``depth.backend: stereo`` (pipeline.depth.stereo.StereoPair, the first two cameras),
``sensor`` (the depth cameras' frames, ``step(..., depths=)``: deploy.interfaces.DepthCamera), or
``fused`` (both: the sensor's depth, stereo's in its holes, pipeline.depth.fused).
``cameras`` (the task's ``tasks.<task>.cameras``) picks the views perceived, as the batch clouds
stage does: one is enough with sensor depth.
Masks: the classical segmenter's colour candidates and its tracker (pipeline.masks.classical:
ObjectTracker, the very loop the batch masks stage runs) fed one frame at a time. Clouds: pipeline.clouds.frame_clouds. Tactile: DIS flow
from the pad's first (unloaded) frame, pooled to the force model's cells, the force model.
Nothing here reads simulator truth.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from pipeline.clouds.fuse import frame_clouds
from pipeline.depth.base import clip_depth_range
from pipeline.depth.fused import fuse
from pipeline.depth.stereo import StereoPair
from pipeline.formats import Prompts, Rig
from pipeline.masks.base import label_names, place_word
from pipeline.masks.classical import (ObjectTracker, claim_lookalikes, colour_candidates, colour_words, hsv_video,
                                      lookalike_groups)


# depth.backend values online perception runs: stereo on the first two cameras' frames, the
# depth cameras' own frames (deploy.interfaces.DepthCamera), or both fused
ONLINE_DEPTH = ("stereo", "sensor", "fused")


@dataclass
class PerceivedFrame:
    point_cloud: np.ndarray  # (N, 4) world xyz + label
    scene_cloud: np.ndarray | None  # (M, 3); None when not asked for (OnlinePerception's scene_cloud)
    manipulated: np.ndarray  # (K, 3) distinct manipulated points
    visible: bool  # enough manipulated points
    labels: np.ndarray  # (C, H, W) uint8


class PartTimes:
    """Wall milliseconds per named part (stereo, masks, clouds, dis, force), summed since the
    last ``take()``: the runner keeps them per control step for ``ocra bench deploy``."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    @contextmanager
    def part(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.ms[name] = self.ms.get(name, 0.0) + (time.perf_counter() - t0) * 1000.0

    def take(self) -> dict[str, float]:
        out, self.ms = self.ms, {}
        return out


class _OnlineTrack:
    """pipeline.masks.classical's ObjectTracker, fed one frame per call: until the object is
    first found each frame tries to acquire it; a lost frame is an empty mask."""

    def __init__(self, p, place: str | None = None, static: bool = False) -> None:
        self.tracker = ObjectTracker(p, place, static)

    def step(self, cand: np.ndarray) -> np.ndarray:
        t = self.tracker
        mask = t.acquire(cand) if t.ref is None else t.step(cand)
        return np.zeros(cand.shape, bool) if mask is None else mask


class OnlinePerception:
    """Stereo depth + classical masks with tracking + clouds for one set of camera frames."""

    def __init__(self, rig: Rig, prompts: Prompts, depth_params=None, mask_params=None, cloud_params=None,
                 params_path=None, scene_cloud: bool = True, task_params: dict | None = None,
                 cameras=()) -> None:
        """``task_params``: the task's perception overrides (tasks.<task>.params, dotted keys), so
        the loop perceives as the task's stages did; a section handed in is taken as it is.
        ``cameras``: the rig cameras perceived (empty: the first two, or every one with sensor depth)."""
        from dataclasses import replace

        from pipeline.config import load_section
        from pipeline.tasks import perceived_cameras, section_overrides

        def section(name: str):
            return load_section(name, params_path, overrides=section_overrides(task_params, name) or None)

        self.depth_p = depth_params or section("depth")
        self.mask_p = mask_params or section("masks")
        self.cloud_p = cloud_params or section("clouds")
        # a policy that never reads the scene cloud: back-project one pixel per view for it (its
        # voxels, outliers and FPS were a third of the clouds' time) and hand out None. The object
        # cloud is the same either way: it only reads the object params and draws its random
        # subset first
        self.scene_cloud = bool(scene_cloud)
        self._frame_p = self.cloud_p if scene_cloud else replace(self.cloud_p, scene_stride=1 << 16, scene_rgb=False)
        if self.depth_p.backend not in ONLINE_DEPTH:
            raise ValueError(f"online perception: depth.backend={self.depth_p.backend!r} does not run online; "
                             f"choose one of {', '.join(ONLINE_DEPTH)}")
        # sensor and fused: the depth cameras' own frames (the caller passes them to step)
        self.needs_depth = self.depth_p.backend in ("sensor", "fused")
        stereo = self.depth_p.backend in ("stereo", "fused")
        try:
            self.rig, self.cams = rig, perceived_cameras(rig.camera_names, cameras)
        except ValueError as e:
            raise ValueError(f"online perception: {e}") from None
        if stereo:
            if len(self.cams) < 2:
                raise ValueError(f"online perception: stereo depth needs two cameras (depth.backend="
                                 f"{self.depth_p.backend}), got {self.cams}; use depth.backend: sensor for one")
            self.cams = self.cams[:2]
        if not self.cams:
            raise ValueError("online perception needs a rig camera")
        self.pair = StereoPair(tuple(self.cams), *(rig.cameras[c] for c in self.cams), self.depth_p) if stereo else None
        cp = self.mask_p.classical
        self.words = [colour_words(n, cp.colours) for n in label_names(prompts)[1:]]
        if any(not w for w in self.words):
            raise ValueError(f"online classical masks need a colour word in every prompt, got {prompts}")
        self.places = [place_word(n) for n in label_names(prompts)[1:]]
        self.groups = lookalike_groups(self.words, self.places)  # tracked jointly, as the batch stage does
        self.reset_tracks()
        self.times = PartTimes()

    def reset_tracks(self) -> None:
        """Forget every object's track: the next frame acquires each anew (the runner's next
        pick, whose manipulated object the prompt's place word names then)."""
        cp = self.mask_p.classical
        self.tracks = {c: [_OnlineTrack(cp, place, static=k > 0) for k, place in enumerate(self.places)]
                       for c in self.cams}

    def step(self, rgbs: dict[str, np.ndarray], seed: int = 0,
             depths: dict[str, np.ndarray] | None = None) -> PerceivedFrame:
        """One set of camera frames; ``depths`` (metres, 0 = none) when ``needs_depth``."""
        if self.needs_depth:
            missing = [c for c in self.cams if depths is None or c not in depths]
            if missing:
                raise ValueError(f"online perception: depth.backend={self.depth_p.backend}, but no depth frame "
                                 f"for {', '.join(missing)}")
            with self.times.part("depth"):
                depth = clip_depth_range(np.stack([depths[c] for c in self.cams]).astype(np.float32)[:, None],
                                         self.depth_p)[:, 0]
                conf = (depth > 0).astype(np.float32)  # as the batch sensor backend: a return is certain
        if self.pair is not None:
            a, b = self.cams
            with self.times.part("stereo"):
                (za, ca), (zb, cb) = self.pair.depth(rgbs[a], rgbs[b])
                matched = clip_depth_range(np.stack([za, zb])[:, None], self.depth_p)[:, 0]
                matched_conf = np.where(matched > 0, np.stack([ca, cb]), 0).astype(np.float32)
            if self.needs_depth:  # fused: the batch backend's rule, on this frame
                depth, conf, _ = fuse(depth, conf, matched, matched_conf, self.depth_p)
            else:
                depth, conf = matched, matched_conf
        cp = self.mask_p.classical
        labels = np.zeros(depth.shape, np.uint8)
        with self.times.part("masks"):
            for c, cam in enumerate(self.cams):
                hsv = hsv_video(rgbs[cam][None], cp.blur_px)
                cands = colour_candidates(hsv, self.words, cp)
                tracks = self.tracks[cam]
                frame = claim_lookalikes([cand[0] for cand in cands], [t.tracker for t in tracks], self.groups)
                for k in reversed(range(len(cands))):  # the manipulated object wins ties
                    labels[c][tracks[k].step(frame[k])] = k + 1
        cams = [self.rig.cameras[c] for c in self.cams]
        with self.times.part("clouds"):
            fc = frame_clouds(list(depth), cams, self._frame_p, labels=list(labels), confidences=list(conf),
                              seed=seed)
        manip = fc.object_cloud[: fc.n_manipulated, :3].astype(np.float64)
        visible = fc.n_manipulated >= self.cloud_p.min_object_points
        return PerceivedFrame(fc.object_cloud, fc.scene_cloud if self.scene_cloud else None, manip, bool(visible),
                              labels)


def grasp_centre(points: np.ndarray) -> tuple[np.ndarray, float]:
    """(xy centre, top z) of an upright object from its visible points: an algebraic circle
    fit of the xy coordinates (the visible side of a cylinder), the centroid when that fit is
    implausible (flat, or a radius outside 1-8 cm)."""
    xy, z = points[:, :2], points[:, 2]
    c = xy.mean(axis=0)
    A = np.c_[2 * (xy - c), np.ones(len(xy))]
    sol, *_ = np.linalg.lstsq(A, ((xy - c) ** 2).sum(1), rcond=None)
    r = np.sqrt(max(sol[2] + sol[0] ** 2 + sol[1] ** 2, 0.0))
    centre = c + sol[:2] if 0.01 <= r <= 0.08 and np.linalg.norm(sol[:2]) < 0.06 else c
    return centre, float(np.percentile(z, 98))


class OnlineTactile:
    """Tactile force fields online: DIS flow from each pad's first frame -> cells -> force model."""

    def __init__(self, force_model, cell_px: int, flow_params=None) -> None:
        from pipeline.tactile.flow import make_dis

        self.force_model, self.cell_px = force_model, int(cell_px)
        self.dis = make_dis(flow_params)
        self.reference: dict[str, np.ndarray] = {}
        self.prev: dict[str, np.ndarray] = {}
        self.times = PartTimes()

    @classmethod
    def for_rig(cls, force_model, rig, flow_params=None) -> OnlineTactile:
        """For the rig's pads: the force model's cells in the pads' pixels."""
        pad0 = next(iter(rig.tactile_pads.values()))
        return cls(force_model, max(1, int(round(float(force_model.cell_mm) / pad0.mm_per_px))), flow_params)

    def reset(self) -> None:
        """Take the next frames as the unloaded references (a new grasp, the pads let go)."""
        self.reference.clear()
        self.prev.clear()

    def step(self, pad: str, frame: np.ndarray) -> np.ndarray:
        """One pad's (3, h, w) force field (zeros on its first, reference frame)."""
        return self.step_pads({pad: frame})[pad]

    def step_pads(self, frames: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every pad's field for one control step: DIS per pad, then one force-model batch."""
        from pipeline.tactile.flow import pool_flow

        out, cells = {}, {}
        for pad, frame in frames.items():
            frame = np.ascontiguousarray(frame if frame.ndim == 2 else frame[..., 0])
            H, W = frame.shape
            h, w = H // self.cell_px, W // self.cell_px
            if pad not in self.reference:
                self.reference[pad] = frame
                out[pad] = np.zeros((3, h, w), np.float32)
                continue
            with self.times.part("dis"):
                flow = self.dis.calc(self.reference[pad], frame, self.prev.get(pad))
                self.prev[pad] = flow
                cells[pad] = pool_flow(flow[None], self.cell_px)[0]
        if cells:
            with self.times.part("force"):
                fields = np.asarray(self.force_model.predict(np.stack(list(cells.values()))), np.float32)
            out.update(zip(cells, fields))
        return {pad: out[pad] for pad in frames}


def force_model_or_none(params_path=None):
    """The trained tactile force model named by params.yaml's `tactile_forces` section, or None
    when it is missing or unreadable (the runner then falls back to the gripper's own sensing)."""
    from pipeline.config import ParamsError, load_section
    from pipeline.tactile.force_model import load_force_model

    try:
        return load_force_model(load_section("tactile_forces", params_path))
    except (FileNotFoundError, OSError, ValueError, ParamsError):
        return None


def field_totals(field: np.ndarray) -> tuple[float, float]:
    """(normal, |shear|) totals of one pad's (3, h, w) force field."""
    return float(field[0].sum()), float(np.hypot(field[1].sum(), field[2].sum()))
