"""The ``simulate`` section of params.yaml: everything the simulator's episodes depend on.

Every field has a default, so an empty (or missing) section is valid::

    simulate:
      fps: 20
      duration_s: {stack: 4.5}   # per task, or one number for every task; default: the world's
      fast_render: true
      rig: parallel              # a camera preset (RIG_PRESETS: parallel, converging) ...
      # cameras:                 # ... or, with rig: null (or left out), your own cameras
      #   cam0: {pos: [-0.10, -0.52, 0.45], lookat: [-0.10, 0.03, 0.0], fovy_deg: 55}
      #   cam1: {pos: [0.10, -0.52, 0.45], lookat: [0.10, 0.03, 0.0], fovy_deg: 55}
      sensor_depth: {noise_std_mm_at_1m: 2.5}
      demonstrator: {speed_scale: [0.9, 1.25], tremor_mm: [0.5, 1.2]}
      randomise: {rig: true, lights: true, textures: true, distractors: true}   # per episode; all off by default

World frame (= rig frame): origin at the centre of the table top, z up, y away from the
cameras (toward the demonstrator), x to the cameras' right. Metres, degrees only where the
key says ``_deg``. See docs/sim.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pipeline.config import section

WHITE_SIDES = ("left", "right", "random")


def _check_range(name: str, lo_hi: tuple[float, float], lo: float | None = None) -> None:
    a, b = lo_hi
    if a > b:
        raise ValueError(f"{name}: range [{a}, {b}] has min > max")
    if lo is not None and a < lo:
        raise ValueError(f"{name}: values must be >= {lo}, got {a}")


@dataclass(frozen=True)
class CameraPose:
    """A fixed camera looking from ``pos`` toward ``lookat`` (world, metres); square pixels.

    The image's x axis is kept horizontal (no roll), so cameras that share a viewing
    direction and differ only in x form a rectified stereo pair.
    """

    pos: tuple[float, float, float]
    lookat: tuple[float, float, float]
    fovy_deg: float = 55.0

    def __post_init__(self) -> None:
        if not 5.0 <= self.fovy_deg <= 150.0:
            raise ValueError(f"fovy_deg: expected 5..150 degrees, got {self.fovy_deg}")
        d = [b - a for a, b in zip(self.pos, self.lookat)]
        if sum(x * x for x in d) < 1e-8:
            raise ValueError("lookat: must differ from pos")
        if d[0] ** 2 + d[1] ** 2 < 1e-8:
            raise ValueError("lookat: straight up/down views are not supported (roll undefined)")


def _parallel_rig() -> dict[str, CameraPose]:
    # Two cameras 20 cm apart along x with parallel optical axes (same viewing direction),
    # 0.71 m from the workspace centre, pitched ~39 degrees down: a rectified stereo pair.
    return {
        "cam0": CameraPose(pos=(-0.10, -0.52, 0.45), lookat=(-0.10, 0.03, 0.0), fovy_deg=55.0),
        "cam1": CameraPose(pos=(0.10, -0.52, 0.45), lookat=(0.10, 0.03, 0.0), fovy_deg=55.0),
    }


def _converging_rig() -> dict[str, CameraPose]:
    # cam0 as in the parallel pair; cam1 40 cm to its right, turned in to look at the table's
    # centre: 23 degrees between the optical axes. Rectifying this pair warps cam1's image
    # strongly, which is what a user's own converging rig does to stereo (docs/status.md).
    return {
        "cam0": CameraPose(pos=(-0.10, -0.52, 0.45), lookat=(-0.10, 0.03, 0.0), fovy_deg=55.0),
        "cam1": CameraPose(pos=(0.30, -0.50, 0.45), lookat=(0.0, 0.03, 0.0), fovy_deg=50.0),
    }


# `simulate.rig`: named camera rigs, so a stage's metrics can be compared across rigs by
# switching one param (docs/sim.md "Rig presets")
RIG_PRESETS = {"parallel": _parallel_rig, "converging": _converging_rig}


@dataclass(frozen=True)
class RandomiseConfig:
    """Per-episode draws of the camera rig and the look (sim/randomise.py, docs/sim.md
    "Randomised scenes"). Off by default: the episodes of a task then share one rig and one look.

    With ``rig`` on, every episode gets its own cameras around the table, each looking at the
    workspace from its own azimuth, elevation and distance (episodes/<id>/rig.json); the task's
    rig.json keeps the nominal rig (the one the robot's evaluation uses)."""

    rig: bool = False
    lights: bool = False  # the key light's place, brightness and colour, the fill and the ambient
    textures: bool = False  # the table's, floor's and wall's colours, the table's texture scale and marks
    distractors: bool = False  # the clutter: how many, of which kinds (more than the usual four), shades
    separation_deg: tuple[float, float] = (10.0, 50.0)  # azimuth between cam0 and cam1, seen from the table
    azimuth_deg: tuple[float, float] = (-20.0, 20.0)  # the rig's middle (0: straight in front, -y)
    elevation_deg: tuple[float, float] = (30.0, 50.0)  # per camera, above the table's plane
    distance_m: tuple[float, float] = (0.6, 0.8)  # per camera, to its look-at point
    fovy_deg: tuple[float, float] = (48.0, 60.0)
    lookat_jitter_m: float = 0.05  # each camera's look-at point, around the workspace's centre
    distractor_count: tuple[int, int] = (1, 5)  # with ``distractors``: objects per episode (min, max)

    def __post_init__(self) -> None:
        _check_range("randomise.separation_deg", self.separation_deg, 1.0)
        _check_range("randomise.azimuth_deg", self.azimuth_deg, -80.0)
        _check_range("randomise.elevation_deg", self.elevation_deg, 10.0)
        _check_range("randomise.distance_m", self.distance_m, 0.3)
        _check_range("randomise.fovy_deg", self.fovy_deg, 20.0)
        if self.separation_deg[1] > 90 or self.azimuth_deg[1] > 80 or self.elevation_deg[1] > 80:
            raise ValueError("randomise: separation_deg <= 90, azimuth_deg within +-80 and elevation_deg <= 80 "
                             "(beyond, a camera no longer sees the workspace from the demonstrator's far side)")
        _check_range("randomise.distractor_count", self.distractor_count, 0)
        if self.fovy_deg[1] > 100 or not 0 <= self.lookat_jitter_m <= 0.2:
            raise ValueError("randomise: fovy_deg <= 100 and lookat_jitter_m in [0, 0.2]")

    @property
    def any(self) -> bool:
        return self.rig or self.lights or self.textures or self.distractors


@dataclass(frozen=True)
class VideoConfig:
    crf: int = 16
    pix_fmt: str = "yuv444p"
    rgb_noise_std: float = 0.0  # additive Gaussian sensor noise on RGB (0-255 units) before encoding

    def __post_init__(self) -> None:
        if not 0 <= self.crf <= 51:
            raise ValueError(f"crf: expected 0..51, got {self.crf}")
        if self.rgb_noise_std < 0:
            raise ValueError("rgb_noise_std: must be >= 0")


@dataclass(frozen=True)
class SensorDepthConfig:
    """RealSense-D455-like degradation of the truth depth (sim/sensor_depth.py, docs/sim.md)."""

    enabled: bool = True
    # Axial noise std grows with z^2 (stereo: sigma_z = z^2 sigma_d / (f B)); 2.5 mm at 1 m is
    # 0.25 % (D455 spec: < 2 % at 4 m; measured units ~0.5-1 % at 4 m, i.e. 0.1-0.3 % at 1 m).
    noise_std_mm_at_1m: float = 2.5
    noise_correlated_fraction: float = 0.7  # share of the variance that is spatially smooth
    noise_correlation_px: float = 6.0  # length scale of the smooth part (image pixels)
    depth_unit_mm: float = 1.0  # quantisation step (D455 default depth unit: 1 mm)
    min_range_m: float = 0.4
    max_range_m: float = 6.0
    baseline_m: float = 0.095  # projector/imager baseline for occlusion shadows (D455: 95 mm)
    edge_jump_m: float = 0.01  # depth step that counts as a discontinuity
    flying_pixel_prob: float = 0.35  # chance an edge pixel gets an interpolated (flying) depth
    edge_hole_prob: float = 0.25  # chance an edge pixel is dropped
    dark_threshold: float = 0.10  # RGB luminance (0..1) below which the IR pattern fails
    dark_hole_prob: float = 0.7  # hole probability at zero luminance (ramps up below threshold)
    specular_threshold: float = 0.97  # near-saturated pixels (specular glints) ...
    specular_hole_prob: float = 0.8  # ... are dropped with this probability
    dropout_prob: float = 0.002  # isolated random dropouts
    hole_blob_px: float = 2.0  # holes come in blobs of about this radius

    def __post_init__(self) -> None:
        for name in ("flying_pixel_prob", "edge_hole_prob", "dark_hole_prob",
                     "specular_hole_prob", "dropout_prob", "noise_correlated_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {v}")
        if self.noise_std_mm_at_1m < 0 or self.depth_unit_mm <= 0:
            raise ValueError("noise_std_mm_at_1m must be >= 0 and depth_unit_mm > 0")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("min_range_m must be >= 0 and below max_range_m")


@dataclass(frozen=True)
class DemoStyleConfig:
    """Ranges the scripted human demonstrator draws its style from, once per episode."""

    speed_scale: tuple[float, float] = (0.9, 1.25)  # >1 = faster than nominal
    tremor_mm: tuple[float, float] = (0.5, 1.2)  # RMS of the hand's filtered position noise
    timing_noise: float = 0.12  # relative std of each segment's duration
    grip_force_n: tuple[float, float] = (5.0, 9.0)  # squeeze per pad after contact
    yaw_deg: tuple[float, float] = (-30.0, 30.0)  # hand yaw at the grasp (0: fingers along x)
    tilt_deg: float = 4.0  # max wrist tilt about x / y
    aim_error_mm: float = 2.0  # std of where the hand aims relative to the cup axis
    place_error_mm: float = 8.0  # std of where the cup is put relative to the target centre

    def __post_init__(self) -> None:
        _check_range("speed_scale", self.speed_scale, 0.1)
        _check_range("tremor_mm", self.tremor_mm, 0.0)
        _check_range("grip_force_n", self.grip_force_n, 0.5)
        _check_range("yaw_deg", self.yaw_deg)
        if self.grip_force_n[1] > 18.0:
            raise ValueError("grip_force_n: the gripper's force limit is 20 N per finger")
        if not 0 <= self.timing_noise < 0.5:
            raise ValueError("timing_noise: expected 0 <= value < 0.5")


@section("simulate")
@dataclass(frozen=True)
class SimConfig:
    fps: int = 20
    width: int = 224
    height: int = 224
    # episode length per task name, or one number for all; a task not named: its world's DURATION_S
    duration_s: dict[str, float] | float = field(default_factory=dict)
    physics_dt: float = 0.002  # adjusted so that a frame is a whole number of steps
    fast_render: bool = True  # True: no MSAA, no shadows (~3x faster); False: MSAA 4 + shadows
    distractors: tuple[int, int] = (2, 3)  # how many distractor objects per episode (min, max)
    video: VideoConfig = field(default_factory=VideoConfig)
    # rig: a preset of RIG_PRESETS, which gives the cameras; None: ``cameras`` as given (the
    # parallel pair when none are). Both at once must agree (so dataclasses.replace keeps working).
    rig: str | None = None
    cameras: dict[str, CameraPose] = field(default_factory=dict)
    sensor_depth: SensorDepthConfig = field(default_factory=SensorDepthConfig)
    demonstrator: DemoStyleConfig = field(default_factory=DemoStyleConfig)
    randomise: RandomiseConfig = field(default_factory=RandomiseConfig)
    # Weight Sort's white tray: on the left (x < 0) of the table, the right, or either (drawn
    # per scene). A sorting station keeps its bins in place; with `random` the goal is the
    # tray whose colour the weight names, a visual binding on top of the touch
    weight_sort_white_side: str = "left"

    def __post_init__(self) -> None:
        if self.weight_sort_white_side not in WHITE_SIDES:
            raise ValueError(f"weight_sort_white_side: expected one of {WHITE_SIDES}, got {self.weight_sort_white_side!r}")
        if self.fps <= 0 or self.fps > 200:
            raise ValueError(f"fps: expected 1..200, got {self.fps}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not 16 <= v <= 2048:
                raise ValueError(f"{name}: expected 16..2048 pixels, got {v}")
        if self.rig is not None and self.rig not in RIG_PRESETS:
            raise ValueError(f"rig: expected one of {', '.join(RIG_PRESETS)} (or null with your own cameras:), got {self.rig!r}")
        preset = RIG_PRESETS[self.rig or "parallel"]()
        if not self.cameras:
            object.__setattr__(self, "cameras", preset)
        elif self.rig is not None and self.cameras != preset:
            raise ValueError(f"rig: {self.rig!r} is a preset, and cameras: gives other cameras; "
                             "drop cameras: to use the preset, or set rig: null to use your own")
        for name in self.cameras:
            if not name.isidentifier():
                raise ValueError(f"cameras: camera name {name!r} must be a plain identifier")
        if not 1e-4 <= self.physics_dt <= 0.01:
            raise ValueError(f"physics_dt: expected 0.0001..0.01 s, got {self.physics_dt}")
        d = self.duration_s
        values = d.values() if isinstance(d, dict) else [d]
        if any(not v > 0 for v in values):
            raise ValueError("duration_s: durations must be positive")
        _check_range("distractors", self.distractors, 0)

    # ------------------------------------------------------------------ derived

    def duration_for(self, task: str, default: float) -> float:
        """The episode length of ``task`` (``default``: its world's DURATION_S)."""
        d = self.duration_s
        if isinstance(d, dict):
            return float(d.get(task, default))
        return float(d)

    def n_frames(self, task: str, default_duration_s: float) -> int:
        return max(1, int(round(self.duration_for(task, default_duration_s) * self.fps)))

    @property
    def substeps(self) -> int:
        """Physics steps per recorded frame."""
        return max(1, int(round(1.0 / (self.fps * self.physics_dt))))

    @property
    def timestep(self) -> float:
        """The physics step actually used: exactly 1 / (fps * substeps)."""
        return 1.0 / (self.fps * self.substeps)

    @property
    def camera_names(self) -> list[str]:
        return list(self.cameras)


def load_sim_config(path=None, overrides: dict | None = None) -> SimConfig:
    """The simulate section of params.yaml when the file exists, else the defaults."""
    from pipeline.config import load_section, params_path

    if params_path(path).is_file():
        return load_section("simulate", path, overrides)
    if overrides:
        from pipeline.config import apply_overrides, from_dict

        data = apply_overrides({"simulate": {}}, overrides)["simulate"]
        return from_dict(SimConfig, data, "simulate")
    return SimConfig()
