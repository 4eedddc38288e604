"""Safety limits between the policy and the robot. Each limit has its own typed stop reason.

A check either lets the command through, CLAMPS it (and records a :class:`SafetyEvent`, so a
trial's log says what was limited), or raises :class:`SafetyStop` with a :class:`StopReason`.
On a stop the runner halts the arm (``Robot.stop()``) and, where ``reason.opens_gripper``,
opens the gripper; the evaluation counts the trial as a process failure with that reason.

Checks (parameters: ``deploy.safety`` and ``deploy.force``):

- workspace bounds: the TCP target must lie in an axis-aligned box in the ROBOT BASE frame;
  ``workspace_mode: clamp`` projects it onto the box, ``stop`` stops.
- step size: translation and rotation per control step are clamped to
  ``max_step_translation_m`` / ``max_step_rotation_deg``; a step more than
  ``gross_step_factor`` times a limit is a fault (a pose flip, a bad estimate) and stops.
  With a held object (``pivot_tcp``: its origin in the TCP frame) a clamped step is the same
  fraction of the object's own motion, a turn about its origin and a translation of it, so
  the object stays on the path the policy planned for it, only slower (clamping the TCP's
  turn and translation apart would swing a tool held far from its origin off that path).
- held floor (``held_floor_margin_m``, off when null): with an object in hand the TCP target is
  raised so that the object's origin is no lower than where it stood at the grasp, less the
  margin (``keep_above``; clamped, never a stop).
- force ceiling: a grip command never exceeds ``force.ceiling_n`` (clamped); a MEASURED
  force above the ceiling stops and opens the gripper (something is being crushed).
- object lost: no object in ``object_lost_frames`` consecutive frames stops.
- stale observation: an observation older than ``stale_observation_s`` stops (a frozen camera
  would otherwise have the policy replay the same stale scene).

Timestamps are seconds on one clock the runner chooses (``time.monotonic()`` on hardware, sim
time in simulation); the monitor never reads a clock itself, so it is deterministic.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

from deploy.config import ForceLimitParams, SafetyParams
from pipeline.geometry.se3 import make_T, so3_exp, so3_log


class StopReason(str, enum.Enum):
    WORKSPACE = "workspace_bounds"
    STEP_TRANSLATION = "step_translation"
    STEP_ROTATION = "step_rotation"
    FORCE_CEILING = "force_ceiling"
    OBJECT_LOST = "object_lost"
    STALE_OBSERVATION = "stale_observation"
    INVALID_TARGET = "invalid_target"

    @property
    def opens_gripper(self) -> bool:
        """Stops where holding on is the danger (crushing), rather than letting go."""
        return self is StopReason.FORCE_CEILING


class SafetyStop(RuntimeError):
    """Raised by a safety check; ``reason`` says which, ``detail`` the numbers."""

    def __init__(self, reason: StopReason, detail: str):
        super().__init__(f"safety stop ({reason.value}): {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class SafetyEvent:
    """A command the monitor limited without stopping."""

    reason: StopReason
    detail: str


@dataclass
class SafetyMonitor:
    params: SafetyParams
    force: ForceLimitParams
    events: list[SafetyEvent] = field(default_factory=list)
    lost_frames: int = 0

    def reset(self) -> None:
        self.events.clear()
        self.lost_frames = 0

    # ------------------------------------------------------------------ observations

    def check_observation(self, stamp_s: float, now_s: float, what: str = "observation") -> None:
        """Stop when an observation is older than ``stale_observation_s`` (or has no valid stamp)."""
        age = now_s - stamp_s
        if not (math.isfinite(stamp_s) and math.isfinite(now_s)):
            raise SafetyStop(StopReason.STALE_OBSERVATION, f"{what} has no valid timestamp ({stamp_s})")
        if age > self.params.stale_observation_s:
            raise SafetyStop(
                StopReason.STALE_OBSERVATION,
                f"{what} is {age * 1000:.0f} ms old (limit {self.params.stale_observation_s * 1000:.0f} ms)",
            )

    def update_object_visibility(self, visible: bool) -> None:
        """Count consecutive frames without the object; stop at ``object_lost_frames``."""
        self.lost_frames = 0 if visible else self.lost_frames + 1
        if self.lost_frames >= self.params.object_lost_frames:
            raise SafetyStop(
                StopReason.OBJECT_LOST,
                f"object not seen for {self.lost_frames} consecutive frames "
                f"(limit {self.params.object_lost_frames})",
            )

    # ------------------------------------------------------------------ forces

    def limit_grip_command(self, force_n: float) -> float:
        """The grip command, never above the ceiling (nor below zero)."""
        if not math.isfinite(force_n):
            raise SafetyStop(StopReason.INVALID_TARGET, f"grip force command is {force_n}")
        if force_n > self.force.ceiling_n:
            detail = f"grip command {force_n:.1f} N clamped to {self.force.ceiling_n:.1f} N"
            self.events.append(SafetyEvent(StopReason.FORCE_CEILING, detail))
            return self.force.ceiling_n
        return max(0.0, force_n)

    def check_measured_force(self, force_n) -> None:
        """Stop (and open) when any measured grip force exceeds the ceiling."""
        f = float(np.max(np.asarray(force_n, dtype=np.float64)))
        if not math.isfinite(f) or f > self.force.ceiling_n:
            detail = f"measured grip force {f:.1f} N above the ceiling {self.force.ceiling_n:.1f} N"
            raise SafetyStop(StopReason.FORCE_CEILING, detail)

    # ------------------------------------------------------------------ motion

    def limit_target(self, T_base_from, T_base_target, pivot_tcp=None) -> np.ndarray:
        """A safe TCP target (base frame) for one control step from ``T_base_from`` (the last
        commanded target, or the measured TCP pose on the first step). ``pivot_tcp``: the held
        object's origin in the TCP frame, about which a clamped step turns (module docstring).

        Step limits apply first, then the workspace box; the box is convex and the start is
        inside it, so projecting onto it can only shorten the step.
        """
        if pivot_tcp is not None:
            return self._limit_about(np.asarray(T_base_from, float), np.asarray(T_base_target, float),
                                     np.asarray(pivot_tcp, float))
        T0 = np.asarray(T_base_from, dtype=np.float64)
        T1 = np.asarray(T_base_target, dtype=np.float64)
        p = self.params
        t0, t1 = T0[:3, 3], T1[:3, 3]
        # rotation increment in world (base) axes, the same convention as the actions
        omega, dist = self._step_sizes(T0, T1)
        angle = math.degrees(float(np.linalg.norm(omega)))
        step = t1 - t0
        limit_mm = p.max_step_translation_m * 1000
        if dist > p.max_step_translation_m:
            step = step * (p.max_step_translation_m / dist)
            detail = f"step {dist * 1000:.1f} mm clamped to {limit_mm:.1f} mm"
            self.events.append(SafetyEvent(StopReason.STEP_TRANSLATION, detail))
        limit_deg = p.max_step_rotation_deg
        if angle > limit_deg:
            omega = omega * (limit_deg / angle)
            detail = f"rotation {angle:.1f} deg clamped to {limit_deg:g} deg"
            self.events.append(SafetyEvent(StopReason.STEP_ROTATION, detail))
        R = so3_exp(omega) @ T0[:3, :3]
        t = self._inside_workspace(t0 + step)
        return make_T(R, t)

    def keep_above(self, T_base_tcp: np.ndarray, pivot_tcp: np.ndarray, floor_z: float) -> np.ndarray:
        """``T_base_tcp`` raised so the held object's origin (``pivot_tcp`` in the TCP frame) is
        at least ``floor_z`` high (base frame)."""
        z = float(T_base_tcp[:3, :3][2] @ pivot_tcp + T_base_tcp[2, 3])
        if z >= floor_z:
            return T_base_tcp
        T = np.array(T_base_tcp, dtype=np.float64)
        T[2, 3] += floor_z - z
        self.events.append(SafetyEvent(StopReason.WORKSPACE, f"held object's origin raised {(floor_z - z) * 1000:.1f} "
                                                             "mm to the floor where it stood at the grasp"))
        return T

    def _step_sizes(self, T0: np.ndarray, T1: np.ndarray) -> tuple[np.ndarray, float]:
        """(rotation vector, TCP distance) of the step from T0 to T1; a target that is no
        transform, or a step past ``gross_step_factor`` times a limit, is a stop, not a clamp."""
        if T1.shape != (4, 4) or not np.all(np.isfinite(T1)):
            raise SafetyStop(StopReason.INVALID_TARGET, f"TCP target is not a finite 4x4 transform: {T1!r}")
        p, gross = self.params, self.params.gross_step_factor
        omega = so3_log(T1[:3, :3] @ T0[:3, :3].T)
        angle = math.degrees(float(np.linalg.norm(omega)))
        dist = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        if dist > gross * p.max_step_translation_m:
            raise SafetyStop(StopReason.STEP_TRANSLATION, f"step of {dist * 1000:.0f} mm exceeds {gross:g}x the "
                                                          f"{p.max_step_translation_m * 1000:.0f} mm limit")
        if angle > gross * p.max_step_rotation_deg:
            raise SafetyStop(StopReason.STEP_ROTATION, f"rotation of {angle:.1f} deg exceeds {gross:g}x the "
                                                       f"{p.max_step_rotation_deg:g} deg limit")
        return omega, dist

    def _limit_about(self, T0: np.ndarray, T1: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """The step from T0 to T1 as the held object's motion (its origin T @ pivot), scaled by
        the largest fraction whose TCP step is within both limits (bisection: the TCP's path
        along the object's screw is not straight)."""
        p = self.params
        omega, dist = self._step_sizes(T0, T1)
        angle = math.degrees(float(np.linalg.norm(omega)))
        o0, o1 = T0[:3, :3] @ pivot + T0[:3, 3], T1[:3, :3] @ pivot + T1[:3, 3]

        def at(s: float) -> np.ndarray:  # the TCP with the object moved by the fraction s
            R = so3_exp(omega * s) @ T0[:3, :3]
            return make_T(R, o0 + s * (o1 - o0) - R @ pivot)

        def ok(s: float) -> bool:
            return (np.linalg.norm(at(s)[:3, 3] - T0[:3, 3]) <= p.max_step_translation_m + 1e-9
                    and s * angle <= p.max_step_rotation_deg + 1e-9)

        s = 1.0
        if not ok(1.0):
            lo, hi = 0.0, 1.0
            for _ in range(30):
                lo, hi = ((lo + hi) / 2, hi) if ok((lo + hi) / 2) else (lo, (lo + hi) / 2)
            s = lo
            turned_most = angle * s >= p.max_step_rotation_deg - 1e-6
            why = StopReason.STEP_ROTATION if turned_most else StopReason.STEP_TRANSLATION
            self.events.append(SafetyEvent(why, f"step {dist * 1000:.1f} mm, {angle:.1f} deg scaled by {s:.2f} "
                                                "about the held object's origin"))
        T = at(s)
        T[:3, 3] = self._inside_workspace(T[:3, 3])
        return T

    def _inside_workspace(self, t: np.ndarray) -> np.ndarray:
        lo = np.asarray(self.params.workspace_min)
        hi = np.asarray(self.params.workspace_max)
        if np.all(t >= lo) and np.all(t <= hi):
            return t
        where = ", ".join(
            f"{axis}={v:.3f} outside [{a:.3f}, {b:.3f}]"
            for axis, v, a, b in zip("xyz", t, lo, hi)
            if not a <= v <= b
        )
        if self.params.workspace_mode == "stop":
            raise SafetyStop(StopReason.WORKSPACE, f"TCP target {where} (robot base frame, m)")
        self.events.append(SafetyEvent(StopReason.WORKSPACE, f"TCP target clamped into the box: {where}"))
        return np.clip(t, lo, hi)
