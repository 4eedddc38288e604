"""The ``deploy`` section of params.yaml (the ``evaluate`` and ``paper`` sections:
deploy/evaluation_params.py).

Every field has a default, so empty sections are valid::

    deploy:
      rate_hz: 10
      horizon: {execute_steps: null, playback_speed: 0.5, replan_lead_steps: 2}   # null: n_action_steps
      grip_pid: {kp: 0.2, ki: 2.0, kd: 0.0, feedforward: 0.6}
      force: {min_n: 1.0, max_n: 20.0, ceiling_n: 30.0}
      slip: {friction_coefficient: 0.6, ratio_threshold: 0.8, boost_n: 2.0}
      safety:
        workspace_min: [-0.5, -0.5, 0.005]    # robot base frame, metres
        workspace_max: [0.5, 0.5, 0.6]
        workspace_mode: clamp                 # or stop
        max_step_translation_m: 0.03
        max_step_rotation_deg: 15
      hardware:
        robot: fairino                        # sim | fairino
        gripper: jodell                       # sim | jodell
        camera: realsense                     # sim | realsense
        fairino: {ip: 192.168.58.2}
        jodell: {port: /dev/ttyUSB0, baudrate: 115200, slave_id: 9}
        realsense: {serials: {cam0: "123456789012", cam1: "210987654321"}}
        tactile: camera                       # sim | camera (a camera looking at each pad's gel)
        tactile_camera: {sources: {left: 2, right: 3}}   # UVC device index or video path per pad


Frames and units follow the project: metres, newtons, seconds; degrees only where the key
says ``_deg``. Workspace bounds are in the ROBOT BASE frame (what the arm's controller checks),
not the rig frame. See docs/deploy.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from pipeline.config import section


@dataclass(frozen=True)
class HorizonParams:
    """Receding horizon: execute ``execute_steps`` of each predicted chunk, then re-plan.

    ``playback_speed`` is the fraction of the demonstrations' speed the plan is executed at:
    one control step advances ``data_fps / rate_hz * playback_speed`` actions (frames), at
    least one. People move faster than a robot's step limit allows (the simulated demos peak at
    ~0.5 m/s, 2.5 cm per frame; the limit is 3 cm per 0.1 s step): at full speed the clamped
    commands fall behind the plan until the gap reads as a gross step and stops the trial."""

    execute_steps: int | None = None  # None: the policy's own n_action_steps
    playback_speed: float = 0.5
    # control steps from the observation a chunk is predicted from to the step it is spliced in
    # at: the prediction's latency budget, its first `lead` actions skipped (deploy/planner.py,
    # docs/deploy.md "Re-planning"); 2 gives a prediction two steps but plans from older views
    replan_lead_steps: int = 2
    # at most this fraction of a chunk (at least 1 step, at most half); on val Stack's 8-action
    # chunks kept 95 % with a lead of 2, Weight Sort's 4 fell 90 -> 50 % (0.25: Stack 2, WS 1)
    max_lead_fraction: float = 0.25
    # where the background prediction runs: its own process (deploy/prediction_process.py: no
    # interpreter lock shared with the loop) or a thread of the loop's process (it then pauses
    # while a control step runs)
    prediction_worker: str = "process"
    # the prediction worker's Linux niceness (0-19): the loop preempts it, so it runs on the core
    # time the loop leaves idle (for a thread this cannot keep it off the interpreter lock)
    prediction_nice: int = 19
    # the trial's first chunk: 0 predicts it at the first control step, which waits for it; k
    # predicts it in the background from the grasp's settling squeeze, k control steps before
    # the first (at most the settle, runner.SETTLE_S); the arm holds still meanwhile, so none
    # of its actions are skipped. 1 cut the first step's wait (94-138 -> 20-79 ms) but not the
    # p95/p50 ratio, and won 53 of 60 val trials against 54 (docs/status.md): not the default
    first_chunk_lead_steps: int = 0

    def __post_init__(self) -> None:
        if self.first_chunk_lead_steps < 0:
            raise ValueError(f"first_chunk_lead_steps: expected >= 0, got {self.first_chunk_lead_steps}")
        if self.prediction_worker not in ("process", "thread"):
            raise ValueError(f"prediction_worker: expected process or thread, got {self.prediction_worker!r}")
        if self.replan_lead_steps < 1:
            raise ValueError(f"replan_lead_steps: expected >= 1, got {self.replan_lead_steps}")
        if not 0 < self.max_lead_fraction <= 0.5:
            raise ValueError(f"max_lead_fraction: expected (0, 0.5], got {self.max_lead_fraction}")
        if not 0 <= self.prediction_nice <= 19:
            raise ValueError(f"prediction_nice: expected 0..19, got {self.prediction_nice}")
        if self.execute_steps is not None and self.execute_steps < 1:
            raise ValueError(f"execute_steps: expected >= 1 or null, got {self.execute_steps}")
        if not 0 < self.playback_speed <= 1:
            raise ValueError(f"playback_speed: expected (0, 1], got {self.playback_speed}")


@dataclass(frozen=True)
class GripPidParams:
    """Grip-force PID (force command in N from force errors in N), see deploy/grip_force.py.

    ``u = feedforward * r + kp * e + I - kd * d(y)/dt`` with ``e = r_model - y``: the feedback
    terms track ``r_model``, the setpoint passed through a first-order lag of
    ``reference_tau_s`` (how fast the grip can follow), so the integrator does not charge
    while the gripper is still on its way. The defaults are tuned on the test plant (gain
    0.7..1.0, 50..150 ms lag, 1..2 steps of delay at 10 Hz); retune on a new gripper.
    """

    kp: float = 0.2
    ki: float = 2.0  # 1/s
    kd: float = 0.0  # s; derivative on measurement, low-passed (tactile forces are noisy)
    feedforward: float = 0.6
    reference_tau_s: float = 0.3
    derivative_cutoff_hz: float = 2.0
    anti_windup: Literal["back_calculation", "conditional"] = "back_calculation"
    tracking_gain: float = 5.0  # 1/s, back-calculation: how fast the integrator unwinds

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "feedforward", "reference_tau_s", "tracking_gain"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")
        if self.derivative_cutoff_hz <= 0:
            raise ValueError(f"derivative_cutoff_hz: must be > 0, got {self.derivative_cutoff_hz}")


@dataclass(frozen=True)
class ForceLimitParams:
    """Grip force limits (N). Commands stay in [min_n, max_n]; ``ceiling_n`` is the hard limit:
    no command ever exceeds it, and a MEASURED force above it stops the trial and opens."""

    min_n: float = 1.0  # while grasping: never let go by commanding ~0
    max_n: float = 20.0
    ceiling_n: float = 30.0

    def __post_init__(self) -> None:
        if not 0 <= self.min_n <= self.max_n <= self.ceiling_n:
            raise ValueError(
                f"expected 0 <= min_n <= max_n <= ceiling_n, got {self.min_n}, {self.max_n}, {self.ceiling_n}"
            )


@dataclass(frozen=True)
class ReleaseParams:
    """When to let go: once the object has been carried, the policy's grip force falling under
    ``below_n`` means release, but only after ``confirm_steps`` consecutive control steps say
    so (the grip and the pose hold meanwhile): one low sample of a stochastic policy mid-air
    would otherwise drop the object. When the pads show that something else holds the object
    (``supported``), the first low step releases: the object has been set down, and waiting
    lets the next chunk, which sees the contact forces, lift it again.

    Supported: the total pad shear leaves the band the carried object's weight put it in,
    below ``unloaded_fraction`` of the carried shear (the support took the weight) or above
    ``pushed_factor`` times it (the arm presses the object onto the support), and by at least
    ``support_min_n``. The carried shear is a running mean of the total shear while lifted.
    Tactile feedback only: with the gripper's force reading there is no shear, and the rule is off.

    The ``hold`` rule (a tool kept in hand) never lets go, so its trial ends when the policy's
    plan has come to rest: once carried, the planned gripper path slower than ``still_m_s`` for
    ``still_steps`` consecutive control steps (a demonstrator who keeps gripping never lowers
    the grip force, so that signal alone would run every trial to ``max_trial_s``).
    """

    below_n: float = 0.8
    confirm_steps: int = 3
    unloaded_fraction: float = 0.3
    pushed_factor: float = 2.0
    support_min_n: float = 0.3
    still_m_s: float = 0.015
    still_steps: int = 5

    def __post_init__(self) -> None:
        if self.below_n <= 0:
            raise ValueError(f"below_n: must be > 0, got {self.below_n}")
        if self.confirm_steps < 1:
            raise ValueError(f"confirm_steps: must be >= 1, got {self.confirm_steps}")
        if not 0 <= self.unloaded_fraction < 1 or self.pushed_factor <= 1 or self.support_min_n < 0:
            raise ValueError("unloaded_fraction must be in [0, 1), pushed_factor > 1, support_min_n >= 0")
        if self.still_m_s <= 0 or self.still_steps < 1:
            raise ValueError(f"still_m_s must be > 0 and still_steps >= 1, got {self.still_m_s}, {self.still_steps}")

    def supported(self, shear_total: float, carried_shear: float | None) -> bool:
        """Whether the pads' total shear says the object rests on (or is pressed onto) something."""
        if carried_shear is None:
            return False
        off = abs(shear_total - carried_shear)
        return off >= self.support_min_n and (shear_total <= self.unloaded_fraction * carried_shear
                                              or shear_total >= self.pushed_factor * carried_shear)


@dataclass(frozen=True)
class SlipParams:
    """Slip response: when |shear| / normal rises past ``ratio_threshold * friction_coefficient``
    the object is near the friction cone's edge, so the force setpoint is raised to bring the
    ratio back under the threshold, plus ``boost_n``; the raise then decays at ``decay_n_per_s``."""

    enabled: bool = True
    friction_coefficient: float = 0.6
    ratio_threshold: float = 0.8  # fraction of the friction coefficient
    boost_n: float = 2.0
    decay_n_per_s: float = 2.0

    def __post_init__(self) -> None:
        if self.friction_coefficient <= 0:
            raise ValueError(f"friction_coefficient: must be > 0, got {self.friction_coefficient}")
        if not 0 < self.ratio_threshold <= 1:
            raise ValueError(f"ratio_threshold: expected (0, 1], got {self.ratio_threshold}")
        if self.boost_n < 0 or self.decay_n_per_s < 0:
            raise ValueError("boost_n and decay_n_per_s must be >= 0")


@dataclass(frozen=True)
class SafetyParams:
    """Limits the SafetyMonitor enforces, each with its own stop reason (deploy/safety.py)."""

    workspace_min: tuple[float, float, float] = (-0.5, -0.5, 0.005)  # robot base frame, m
    workspace_max: tuple[float, float, float] = (0.5, 0.5, 0.6)
    workspace_mode: Literal["clamp", "stop"] = "clamp"
    max_step_translation_m: float = 0.03  # per control step: 0.3 m/s at 10 Hz
    max_step_rotation_deg: float = 15.0
    # A step larger than this multiple of the limit is not a policy being eager but a
    # perception or policy fault (e.g. a pose flip): stop instead of clamping.
    gross_step_factor: float = 3.0
    object_lost_frames: int = 5
    stale_observation_s: float = 0.25
    # A held object's origin is kept no lower than where it stood at the grasp, less this (m):
    # it stood on the table then, so a lower target presses it into the table (a held tool's
    # head pushed down slides the handle up through the grip). null: no floor.
    held_floor_margin_m: float | None = 0.0

    def __post_init__(self) -> None:
        if self.held_floor_margin_m is not None and self.held_floor_margin_m < 0:
            raise ValueError(f"held_floor_margin_m: must be >= 0 or null, got {self.held_floor_margin_m}")
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max)):
            raise ValueError(f"workspace: min {self.workspace_min} must be below max {self.workspace_max}")
        if self.max_step_translation_m <= 0 or self.max_step_rotation_deg <= 0:
            raise ValueError("max_step_translation_m and max_step_rotation_deg must be > 0")
        if self.gross_step_factor < 1:
            raise ValueError(f"gross_step_factor: must be >= 1, got {self.gross_step_factor}")
        if self.object_lost_frames < 1:
            raise ValueError(f"object_lost_frames: must be >= 1, got {self.object_lost_frames}")
        if self.stale_observation_s <= 0:
            raise ValueError(f"stale_observation_s: must be > 0, got {self.stale_observation_s}")


@dataclass(frozen=True)
class FairinoParams:
    ip: str = "192.168.58.2"  # the controller's factory default
    tool: int = 0  # tool frame number configured on the controller: make its TCP the gripper frame
    user: int = 0  # user (workpiece) frame number; 0 = the base frame
    velocity_percent: float = 20.0
    blocking: bool = False  # False: stream targets (each control step overrides the last)


@dataclass(frozen=True)
class JodellParams:
    """Jodell gripper over Modbus RTU. ``transport: tcp`` sends the same RTU frames over TCP
    (a transparent RS-485 to Ethernet gateway; also how the tests talk to pymodbus's server)."""

    transport: Literal["serial", "tcp"] = "serial"
    port: str = "/dev/ttyUSB0"
    baudrate: int = 115200
    slave_id: int = 9
    host: str = "127.0.0.1"  # transport: tcp
    tcp_port: int = 502
    timeout_s: float = 0.5
    rated_force_n: float = 100.0  # force at command byte 255: check your model's datasheet
    stroke_m: float = 0.05  # full opening at position byte 0
    speed: int = 255  # 0..255

    def __post_init__(self) -> None:
        if not 1 <= self.slave_id <= 247:
            raise ValueError(f"slave_id: expected 1..247, got {self.slave_id}")
        if not 0 <= self.speed <= 255:
            raise ValueError(f"speed: expected 0..255, got {self.speed}")
        if self.rated_force_n <= 0 or self.stroke_m <= 0:
            raise ValueError("rated_force_n and stroke_m must be > 0")


@dataclass(frozen=True)
class RealsenseParams:
    serials: dict[str, str] = field(default_factory=dict)  # rig camera name -> device serial
    width: int = 640
    height: int = 480
    fps: int = 30


@dataclass(frozen=True)
class TactileCameraParams:
    """Pads that are cameras (deploy/hardware/tactile_camera.py): a UVC device index or a video
    path per pad; ``warmup_frames`` of a live camera are discarded before the reference."""

    sources: dict[str, int | str] = field(default_factory=dict)  # pad name -> device index or path
    warmup_frames: int = 10

    def __post_init__(self) -> None:
        if self.warmup_frames < 0:
            raise ValueError(f"warmup_frames: must be >= 0, got {self.warmup_frames}")


@dataclass(frozen=True)
class HardwareParams:
    """Which adapter drives each device (registry keys, deploy/interfaces.py) and their settings."""

    robot: str = "sim"  # sim | fairino
    gripper: str = "sim"  # sim | jodell
    camera: str = "sim"  # sim | realsense
    tactile: str = "sim"  # sim | camera
    fairino: FairinoParams = field(default_factory=FairinoParams)
    jodell: JodellParams = field(default_factory=JodellParams)
    realsense: RealsenseParams = field(default_factory=RealsenseParams)
    tactile_camera: TactileCameraParams = field(default_factory=TactileCameraParams)


@section("deploy")
@dataclass(frozen=True)
class DeployParams:
    rate_hz: float = 10.0
    horizon: HorizonParams = field(default_factory=HorizonParams)
    grip_pid: GripPidParams = field(default_factory=GripPidParams)
    force: ForceLimitParams = field(default_factory=ForceLimitParams)
    slip: SlipParams = field(default_factory=SlipParams)
    release: ReleaseParams = field(default_factory=ReleaseParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    hardware: HardwareParams = field(default_factory=HardwareParams)

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= 1000:
            raise ValueError(f"rate_hz: expected (0, 1000], got {self.rate_hz}")

    @property
    def dt(self) -> float:
        return 1.0 / self.rate_hz
