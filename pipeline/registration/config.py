"""The `trajectories` section of params.yaml: how adjacent object clouds are registered."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section


@dataclass(frozen=True)
class RobustKernelParams:
    """M-estimator on ICP residuals: outliers (hand pixels at the mask edge, flying depth)
    pull less. Tukey rejects far residuals outright (best near convergence), Huber only
    down-weights them (safer from far away), FACTS.md."""

    kind: Literal["none", "tukey", "huber"] = "huber"
    scale_m: float = 0.002  # residual scale k (about 1-2x the depth noise)


@dataclass(frozen=True)
class QualityGate:
    """A step passes when it explains the clouds and moves plausibly; else it is retried."""

    min_fitness: float = 0.6  # share of source points with a target point within max corr.
    max_inlier_rmse_m: float = 0.003  # point-to-plane: ~the depth noise, not the point spacing
    max_step_translation_m: float = 0.05  # 1 m/s at 20 fps: faster than any hand demo
    max_step_rotation_deg: float = 20.0
    min_points: int = 30  # fewer manipulated points than this: the step is not measurable


@dataclass(frozen=True)
class GlobalRegistrationParams:
    """FPFH features + RANSAC (Open3D), for steps the local registration got wrong."""

    # coarse on purpose: the local registrar refines the result; at 4 mm voxels a step took
    # ~3.5 s on 2 cores, at 6 mm ~0.7 s with the same refined accuracy
    voxel_m: float = 0.006
    normal_radius_m: float = 0.015
    feature_radius_m: float = 0.03
    distance_threshold_m: float = 0.009  # RANSAC inlier distance (1.5 voxels)
    max_iterations: int = 20000  # hypotheses, drawn in batches of 1000 (~10% of FPFH matches are right)
    confidence: float = 0.9  # stop early once this share of the source overlaps the target
    seed: int = 0  # RANSAC draws from a generator with this seed: same trajectory every run


@dataclass(frozen=True)
class KissIcpParams:
    """KISS-ICP (kiss_icp.KissICP) tuned for objects, not LiDAR scans (FACTS.md)."""

    voxel_m: float = 0.006  # its default (max_range / 100) is ~1 m: far too coarse for a cup
    fixed_threshold_m: float = 0.01  # adaptive threshold assumes vehicle motion: fix it
    max_points_per_voxel: int = 20
    max_iterations: int = 500
    convergence: float = 1e-5


@dataclass(frozen=True)
class ObjectModelParams:
    """`reference: model`: the body-frame object model frames are registered against."""

    voxel_m: float = 0.002  # model voxel (about the cloud's point spacing)
    max_points_per_voxel: int = 1  # first come first kept: the model never moves a point
    min_fitness_to_grow: float = 0.8  # a frame joins the model only when it fits this well
    max_points: int = 20000  # stop growing past this (a cup's surface at 2 mm is ~5k)
    # > 0: register with damped point-to-plane (model_track.py), so turns that the shape can't
    # show (a cup about its axis) stay at the prediction; 0: the `method` registrar
    rotation_damping: float = 0.05


@section("trajectories")
@dataclass(frozen=True)
class TrajectoryParams:
    method: Literal["icp_point_to_plane", "icp_point_to_point", "kiss_icp"] = "icp_point_to_plane"
    max_correspondence_m: float = 0.01  # ICP pairs farther apart than this are ignored
    max_iterations: int = 60
    voxel_m: float = 0.0  # extra downsampling before ICP; 0 = use the clouds as they are
    normal_radius_m: float = 0.01  # point-to-plane normals: neighbourhood radius ...
    normal_max_nn: int = 30  # ... and size
    warm_start: bool = True  # initial guess = the previous step's motion (constant velocity)
    # previous: register frame t+1 against frame t. keyframe: against the last keyframe while
    # it still fits (less drift: errors stop adding up at rest), falling back to the previous.
    # model: against a body-frame object model that grows (model_track.py; no drift by design)
    reference: Literal["previous", "keyframe", "model"] = "model"
    keyframe_min_fitness: float = 0.8  # below this overlap with the keyframe, start a new one
    kernel: RobustKernelParams = field(default_factory=RobustKernelParams)
    gate: QualityGate = field(default_factory=QualityGate)
    global_registration: GlobalRegistrationParams = field(default_factory=GlobalRegistrationParams)
    kiss_icp: KissIcpParams = field(default_factory=KissIcpParams)
    model: ObjectModelParams = field(default_factory=ObjectModelParams)

    def __post_init__(self) -> None:
        if self.max_correspondence_m <= 0:
            raise ValueError(f"max_correspondence_m: must be > 0, got {self.max_correspondence_m}")
        if not 0.0 <= self.gate.min_fitness <= 1.0:
            raise ValueError(f"gate.min_fitness: expected 0..1, got {self.gate.min_fitness}")
        if self.model.voxel_m <= 0 or self.model.max_points_per_voxel < 1:
            raise ValueError("model.voxel_m must be > 0 and model.max_points_per_voxel >= 1, got "
                             f"{self.model.voxel_m}, {self.model.max_points_per_voxel}")
        if self.kernel.scale_m <= 0:
            raise ValueError(f"kernel.scale_m: must be > 0, got {self.kernel.scale_m}")
