"""Mask backends: the registry keyed by `masks.backend`, the truth oracle, and segment_episode.

The Protocol, the result type and its checks are pipeline.masks.base's.

`truth` reads the simulator's segmentation (the oracle); it is the only code besides metrics
that may open truth/ (docs/developing.md, "Ground truth is fenced").
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.formats import Episode, Prompts, Rig
from pipeline.masks.base import MaskError, MaskResult, Segmenter, check_masks, label_names
from pipeline.masks.config import MaskParams


class TruthMasks:
    """The simulator's segmentation (truth/truth.zarr `segmentation`): the upper bound."""

    def __init__(self, params: MaskParams):
        self.params = params

    def __call__(self, episode, rig, frames, prompts) -> MaskResult:
        from pipeline.store import open_zarr

        if not episode.has_truth:
            raise MaskError(
                f"episode {episode.dir}: masks.backend=truth needs the simulator's truth/ "
                "folder, which recorded episodes do not have; use classical or grounded_sam2")
        g = open_zarr(episode.truth_path)
        if "segmentation" not in g:
            raise MaskError(f"{episode.truth_path}: no array 'segmentation' for masks.backend=truth")
        seg = np.asarray(g["segmentation"][...])
        stored = list(g.attrs.get("cameras", rig.camera_names))
        missing = [c for c in rig.cameras if c not in stored]
        if missing:
            raise MaskError(f"{episode.truth_path}: no segmentation for camera(s) {missing}")
        seg = seg[[stored.index(c) for c in rig.cameras]]
        names = label_names(prompts)
        # labels past the prompted objects (distractors, if the simulator labels them) are
        # background to every other backend too, so they are here
        labels = np.where(seg < len(names), seg, 0).astype(np.uint8)
        lost: dict[str, dict[str, list[int]]] = {}
        for c, cam in enumerate(rig.cameras):
            present = np.stack([(labels[c] == k).any(axis=(1, 2)) for k in range(1, len(names))])
            lost[cam] = {names[k + 1]: np.flatnonzero(~present[k]).tolist()
                         for k in range(len(names) - 1) if present[k, 0]}
        return MaskResult(labels, list(rig.cameras), names, lost)


def _classical(params: MaskParams):
    from pipeline.masks.classical import ClassicalSegmenter

    return ClassicalSegmenter(params)


def _grounded_sam2(params: MaskParams):
    from pipeline.masks.grounded_sam2 import GroundedSam2Segmenter

    return GroundedSam2Segmenter(params)


# keyed by params `masks.backend`; constructing a backend checks what it needs (model folders)
MASK_BACKENDS: dict[str, Callable[[MaskParams], Segmenter]] = {
    "truth": TruthMasks,
    "classical": _classical,
    "grounded_sam2": _grounded_sam2,
}


def make_segmenter(params: MaskParams) -> Segmenter:
    if params.backend not in MASK_BACKENDS:
        raise MaskError(f"masks.backend={params.backend!r} is not one of {', '.join(MASK_BACKENDS)}")
    return MASK_BACKENDS[params.backend](params)


def segment_episode(params: MaskParams, episode: Episode, rig: Rig, frames: dict[str, np.ndarray],
                    prompts: Prompts, segmenter: Segmenter | None = None) -> MaskResult:
    """Labels for every camera of one episode; `segmenter` reuses one already constructed."""
    segmenter = segmenter if segmenter is not None else make_segmenter(params)
    missing = [c for c in rig.cameras if c not in frames]
    if missing:
        raise MaskError(f"episode {episode.dir}: no frames for camera(s) {missing}")
    result = segmenter(episode, rig, frames, prompts)
    check_masks(result, episode, rig, len(frames[rig.camera_names[0]]))
    return result
