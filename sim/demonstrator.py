"""Shared motion machinery of the scripted human demonstrator (a task world's script uses it;
sim/pick_carry_place.py is the one both current worlds use).

Motion = a chain of minimum-jerk segments (Flash & Hogan 1985: the smooth bell-shaped
velocity of human point-to-point reaching), ``Segment``, plus a physiological tremor
(``tremor_signal``: band-limited noise, ~1 mm RMS: a slow drift below 2 Hz plus an 8-12 Hz
component) added to the hand's position; hand orientations are a yaw plus small wrist tilts
(``hand_quat``). A tool script tips the commanded hand about a point of the tool with
``turn_mocap_about`` (the scoop's back edge, the teapot's spout).

A script (``DemoScript``) drives the gripper of a scene through a mocap body the gripper's free
body is welded to: ``reset(data)`` once, then ``apply(t, data)`` before every physics step. It
names its ``phases`` (recorded per frame by index into that list), the current ``phase``, its
drawn ``style`` (``to_dict()`` goes to the truth attrs) and the ``events`` it saw (seconds).
"""

from __future__ import annotations

import math
from typing import Any, Protocol

import mujoco
import numpy as np
from scipy.signal import butter, sosfiltfilt


class DemoScript(Protocol):
    phases: list[str]
    phase: str | None
    events: dict[str, float]
    style: Any

    def reset(self, data: mujoco.MjData) -> None: ...

    def apply(self, t: float, data: mujoco.MjData) -> None: ...


def min_jerk(s):
    """Minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 for s in [0, 1] (zero vel/acc at both ends)."""
    if isinstance(s, float | int):  # scalar fast path (called every physics step)
        s = 0.0 if s < 0.0 else (1.0 if s > 1.0 else float(s))
    else:
        s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


def hand_quat(yaw: float, tilt_x: float = 0.0, tilt_y: float = 0.0) -> np.ndarray:
    """Hand orientation (wxyz): yaw about world z, then wrist tilts about the hand's x and y
    (= qz * qx * qy, expanded)."""
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    cx, sx = math.cos(tilt_x / 2), math.sin(tilt_x / 2)
    cy, sy = math.cos(tilt_y / 2), math.sin(tilt_y / 2)
    # qz * qx = (cz cx, cz sx, sz sx, sz cx); then * qy
    w, x, y, z = cz * cx, cz * sx, sz * sx, sz * cx
    return np.array([w * cy - y * sy, x * cy - z * sy, w * sy + y * cy, z * cy + x * sy])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=np.float64))
    return m.reshape(3, 3)


def yaw_of(q: np.ndarray) -> float:
    R = quat_to_mat(q)
    return math.atan2(R[1, 0], R[0, 0])


def wrap_pi(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` about the unit ``axis``."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def turn_mocap_about(data: mujoco.MjData, mocap: int, pivot_in_hand: np.ndarray, R_turn: np.ndarray) -> None:
    """Turn the mocap body's commanded pose by ``R_turn`` (world axes) about the point
    ``pivot_in_hand`` (in the mocap body's frame): a hand tipping a tool about its edge or tip."""
    R = quat_to_mat(data.mocap_quat[mocap])
    pos = data.mocap_pos[mocap].copy()
    pivot = pos + R @ pivot_in_hand
    data.mocap_pos[mocap] = pivot + R_turn @ (pos - pivot)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, (R_turn @ R).ravel())
    data.mocap_quat[mocap] = q


def tremor_signal(rng: np.random.Generator, n: int, dt: float, rms_m: float) -> np.ndarray:
    """(n, 3) band-limited hand tremor: drift < 2 Hz (80 % of the variance) + 8-12 Hz."""
    fs = 1.0 / dt
    pad = int(2.0 * fs)  # filter transients stay outside the episode
    white = rng.standard_normal((n + 2 * pad, 3, 2))
    slow = sosfiltfilt(butter(2, 2.0, fs=fs, output="sos"), white[..., 0], axis=0)
    fast = sosfiltfilt(butter(2, (8.0, 12.0), btype="band", fs=fs, output="sos"), white[..., 1], axis=0)
    slow /= slow.std(axis=0) + 1e-12
    fast /= fast.std(axis=0) + 1e-12
    sig = (math.sqrt(0.8) * slow + math.sqrt(0.2) * fast)[pad:pad + n]
    return sig * (rms_m / math.sqrt(3.0))  # rms of the 3-D vector = rms_m


class Segment:
    """A min-jerk move of the commanded pose from (p0, yaw0) to (p1, yaw1) over [t0, t1],
    optionally arched upward by ``arc`` metres at mid-way."""

    def __init__(self, t0, t1, p0, p1, yaw0, yaw1, arc=0.0):
        self.t0, self.t1 = t0, max(t1, t0 + 1e-6)
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)
        self.yaw0, self.yaw1, self.arc = yaw0, yaw1, arc

    def at(self, t: float) -> tuple[np.ndarray, float]:
        m = float(min_jerk((t - self.t0) / (self.t1 - self.t0)))
        p = self.p0 + (self.p1 - self.p0) * m
        p[2] += self.arc * math.sin(math.pi * m)
        return p, self.yaw0 + (self.yaw1 - self.yaw0) * m
