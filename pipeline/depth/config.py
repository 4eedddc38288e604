"""The `depth` section of params.yaml: which depth backend runs and how each one is tuned."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section


@dataclass(frozen=True)
class StereoParams:
    """Rectification + OpenCV StereoSGBM on each calibrated camera pair, no learned weights.

    The disparity search range is derived from the depth range and the rectified
    focal length x baseline, so a new rig needs no disparity tuning.
    """

    pairs: list[tuple[str, str]] = field(default_factory=list)  # [] = the first two cameras
    mode: Literal["sgbm", "sgbm_3way", "hh"] = "sgbm_3way"  # 3way: ~2x faster, same accuracy here
    colour: bool = True  # match on RGB (grey is ~1.5x faster, but blurs the red cup's rims: 4.4 -> 5.4 mm)
    block_size: int = 3  # odd; SGBM matching window (3 fattens object edges least)
    p1_scale: int = 8  # P1 = p1_scale * channels * block_size^2 (OpenCV's recommended values)
    p2_scale: int = 32  # P2 = p2_scale * channels * block_size^2
    uniqueness_ratio: int = 15  # percent margin the best cost must win by
    speckle_window: int = 100  # connected blobs smaller than this (px) are removed ...
    speckle_range: int = 2  # ... when their disparity varies by more than this (px)
    pre_filter_cap: int = 31
    min_texture: float = 0.0  # grey-level std (0-255) a matching window needs, else no depth
    full_texture: float = 3.0  # std at which texture stops lowering the confidence (0 = ignore)
    lr_check: bool = True  # left-right consistency: drop pixels the two views disagree on
    lr_max_diff_px: float = 1.0
    # drop pixels this far above the lowest disparity within edge_radius_px: the foreground
    # SGBM smears over the background at object edges. Off by default: it also eats the
    # objects' own rims, which the masks already separate from the background (on the
    # simulated Stack demos: depth RMSE 31 vs 35 mm, but trajectory errors grow).
    edge_max_jump_px: float = 0.0
    edge_radius_px: int = 3
    rectify_alpha: float = 1.0  # 1 keeps every source pixel in the rectified images
    rectified_scale: float = 0.0  # rectified size / source size; 0 = auto (keep the focal length)
    min_valid_fraction: float = 0.1  # mean valid fraction below this: the pair does not match


@dataclass(frozen=True)
class VggtParams:
    """The VGGT model (facebookresearch/vggt): up to scale, made metric by `depth.scale`."""

    checkpoint: str = "models/vggt/model.safetensors"  # local state dict, .safetensors or .pt
    device: str = "cpu"
    resolution: int = 518  # network input width; height = multiple of 14 keeping aspect
    frames_per_window: int = 4  # time steps per forward pass (all views of each step)
    min_confidence: float = 1.0  # depth_conf below this becomes invalid (VGGT conf starts at 1)


@dataclass(frozen=True)
class ScaleParams:
    """Metric scale for up-to-scale backends from the calibrated baseline."""

    max_rotation_err_deg: float = 5.0  # predicted vs calibrated relative rotation
    max_direction_err_deg: float = 10.0  # predicted vs calibrated baseline direction
    mad_k: float = 3.0  # frame scales beyond k robust sigmas of the median are outliers


@dataclass(frozen=True)
class FusedParams:
    """depth.backend = fused: the sensor's depth, stereo's in the sensor's holes (pipeline/depth/fused.py)."""

    # where both have depth and differ by more than this, neither is kept (mostly the sensor's
    # flying pixels at object edges); 0 (the default) keeps the sensor's depth there. Off
    # because on Stack's rig check it lowered the object's valid share (0.99 -> 0.92-0.97)
    # and no cloud got closer to the true surface (docs/status.md, stop 42)
    max_disagreement_m: float = 0.0


@section("depth")
@dataclass(frozen=True)
class DepthParams:
    backend: Literal["truth", "sensor", "stereo", "vggt", "fused"] = "stereo"
    # depth outside [min, max] is invalid (0); the range also sets the stereo disparity search.
    # 0.4-1.4 m covers the simulated table workspace (cameras ~0.7 m from its centre; a
    # D455-like sensor starts at 0.4 m), and keeps SGBM's search to 80 disparities.
    min_depth_m: float = 0.4
    max_depth_m: float = 1.4
    stereo: StereoParams = field(default_factory=StereoParams)
    vggt: VggtParams = field(default_factory=VggtParams)
    scale: ScaleParams = field(default_factory=ScaleParams)
    fused: FusedParams = field(default_factory=FusedParams)

    def __post_init__(self) -> None:
        if not 0 < self.min_depth_m < self.max_depth_m:
            raise ValueError(f"need 0 < min_depth_m < max_depth_m, got {self.min_depth_m}, {self.max_depth_m}")
        if self.stereo.block_size % 2 == 0 or self.stereo.block_size < 1:
            raise ValueError(f"stereo.block_size must be odd and positive, got {self.stereo.block_size}")
        if self.fused.max_disagreement_m < 0:
            raise ValueError("depth.fused.max_disagreement_m must be >= 0 (0 = off), "
                             f"got {self.fused.max_disagreement_m}")
        if self.vggt.resolution % 14:
            raise ValueError(f"vggt.resolution must be a multiple of 14 (VGGT's patch), got {self.vggt.resolution}")

