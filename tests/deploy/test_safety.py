"""Every safety behaviour on its own: workspace (clamp / stop), step limits (clamp / gross stop),
the held floor, force ceiling, object lost for K frames, stale observations."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from deploy.config import ForceLimitParams, GripPidParams, SafetyParams, SlipParams
from deploy.grip_force import GripForceController
from deploy.safety import SafetyMonitor, SafetyStop, StopReason
from pipeline.geometry.se3 import make_T, rotation_distance_deg, so3_exp, so3_log

START = make_T(np.eye(3), [0.3, 0.0, 0.2])


def monitor(**safety) -> SafetyMonitor:
    return SafetyMonitor(replace(SafetyParams(), **safety), ForceLimitParams())


def moved(dx=0.0, dy=0.0, dz=0.0, rot_deg=0.0, axis=(0.0, 0.0, 1.0), T=START) -> np.ndarray:
    R = so3_exp(np.radians(rot_deg) * np.asarray(axis) / np.linalg.norm(axis)) @ T[:3, :3]
    return make_T(R, T[:3, 3] + [dx, dy, dz])


def test_a_step_within_every_limit_passes_unchanged():
    m = monitor()
    target = moved(dx=0.01, rot_deg=5.0)
    np.testing.assert_allclose(m.limit_target(START, target), target, atol=1e-12)
    assert m.events == []


# ----------------------------------------------------------------------------- workspace


def test_workspace_clamp_projects_the_target_onto_the_box():
    m = monitor(workspace_max=(0.305, 0.5, 0.6))
    safe = m.limit_target(START, moved(dx=0.02))
    np.testing.assert_allclose(safe[:3, 3], [0.305, 0.0, 0.2])
    assert [e.reason for e in m.events] == [StopReason.WORKSPACE]


def test_workspace_stop_mode_stops():
    m = monitor(workspace_min=(-0.5, -0.5, 0.19), workspace_mode="stop")
    with pytest.raises(SafetyStop) as stop:
        m.limit_target(START, moved(dz=-0.02))
    assert stop.value.reason is StopReason.WORKSPACE
    assert "z=0.180" in stop.value.detail


# ----------------------------------------------------------------------------- step limits


def test_translation_step_is_clamped_along_its_direction():
    m = monitor(max_step_translation_m=0.03)
    safe = m.limit_target(START, moved(dx=0.03, dy=0.04))  # 5 cm, limit 3 cm
    np.testing.assert_allclose(safe[:3, 3] - START[:3, 3], [0.018, 0.024, 0.0], atol=1e-12)
    assert [e.reason for e in m.events] == [StopReason.STEP_TRANSLATION]


def test_gross_translation_step_stops():
    m = monitor(max_step_translation_m=0.03, gross_step_factor=3.0)
    with pytest.raises(SafetyStop) as stop:
        m.limit_target(START, moved(dx=0.10))  # > 3 x 3 cm: a fault, not eagerness
    assert stop.value.reason is StopReason.STEP_TRANSLATION


def test_rotation_step_is_clamped_about_the_same_axis():
    m = monitor(max_step_rotation_deg=15.0)
    axis = np.array([1.0, 2.0, 0.5])
    safe = m.limit_target(START, moved(rot_deg=30.0, axis=axis))
    assert rotation_distance_deg(safe, START) == pytest.approx(15.0)
    omega = so3_log(safe[:3, :3] @ START[:3, :3].T)
    np.testing.assert_allclose(omega / np.linalg.norm(omega), axis / np.linalg.norm(axis), atol=1e-9)
    np.testing.assert_allclose(safe[:3, 3], START[:3, 3])
    assert [e.reason for e in m.events] == [StopReason.STEP_ROTATION]


def test_a_clamped_step_with_a_held_object_keeps_the_object_on_its_path():
    """A tool held 12 cm above its origin turning 40 deg about it: the step is scaled as the
    object's own motion, so the object's origin stays on its line and the turn about it
    matches; both limits hold, and within them nothing changes."""
    m = monitor(max_step_translation_m=0.03, max_step_rotation_deg=15.0, gross_step_factor=4.0)
    pivot = np.array([0.0, 0.0, -0.12])  # the object's origin, in the TCP frame
    origin0 = START[:3, :3] @ pivot + START[:3, 3]
    dR = so3_exp(np.radians(40.0) * np.array([1.0, 0.0, 0.0]))
    move = np.array([0.02, 0.0, 0.0])
    target = make_T(dR @ START[:3, :3], origin0 + move - dR @ START[:3, :3] @ pivot)
    safe = m.limit_target(START, target, pivot_tcp=pivot)
    turn = rotation_distance_deg(safe, START)
    assert turn <= 15.0 + 1e-6 and np.linalg.norm(safe[:3, 3] - START[:3, 3]) <= 0.03 + 1e-6
    s = turn / 40.0
    origin = safe[:3, :3] @ pivot + safe[:3, 3]
    np.testing.assert_allclose(origin, origin0 + s * move, atol=1e-6)  # on the object's planned line
    assert len(m.events) == 1 and "held object" in m.events[0].detail
    plain = monitor(max_step_translation_m=0.03, max_step_rotation_deg=15.0, gross_step_factor=4.0)
    apart = plain.limit_target(START, target)  # TCP translation and turn clamped apart
    assert np.linalg.norm(apart[:3, :3] @ pivot + apart[:3, 3] - (origin0 + s * move)) > 0.005
    small = make_T(so3_exp(np.radians(5.0) * np.array([1.0, 0.0, 0.0])), START[:3, 3] + [0.01, 0, 0])
    np.testing.assert_allclose(monitor().limit_target(START, small, pivot_tcp=pivot), small, atol=1e-12)
    with pytest.raises(SafetyStop):
        m.limit_target(START, moved(rot_deg=70.0, axis=(1, 0, 0)), pivot_tcp=pivot)


def test_a_held_object_is_kept_above_where_it_stood():
    """The floor raises a target that would put the held object's origin below it, by just
    that much, and says so; a target above it passes unchanged."""
    m = monitor()
    pivot = np.array([0.0, 0.0, -0.08])  # the object's origin 8 cm below the TCP
    low = moved(dz=-0.05, rot_deg=20.0, axis=(1, 0, 0))
    floor = float((START[:3, :3] @ pivot + START[:3, 3])[2])  # where the origin is now
    raised = m.keep_above(low, pivot, floor)
    assert float((raised[:3, :3] @ pivot + raised[:3, 3])[2]) == pytest.approx(floor)
    np.testing.assert_allclose(raised[:3, :3], low[:3, :3])  # only lifted, never turned
    np.testing.assert_allclose(raised[:2, 3], low[:2, 3])
    assert len(m.events) == 1 and "raised" in m.events[0].detail
    high = moved(dz=0.01)
    assert m.keep_above(high, pivot, floor) is high and len(m.events) == 1
    with pytest.raises(ValueError, match="held_floor_margin_m"):
        SafetyParams(held_floor_margin_m=-0.01)


def test_gross_rotation_step_stops():
    m = monitor(max_step_rotation_deg=15.0, gross_step_factor=3.0)
    with pytest.raises(SafetyStop) as stop:
        m.limit_target(START, moved(rot_deg=60.0, axis=(0, 1, 0)))
    assert stop.value.reason is StopReason.STEP_ROTATION


def test_non_finite_target_stops():
    bad = START.copy()
    bad[0, 3] = np.nan
    with pytest.raises(SafetyStop) as stop:
        monitor().limit_target(START, bad)
    assert stop.value.reason is StopReason.INVALID_TARGET


# ----------------------------------------------------------------------------- forces


def test_grip_command_never_exceeds_the_ceiling():
    m = monitor()
    ceiling = m.force.ceiling_n
    assert m.limit_grip_command(ceiling + 20.0) == ceiling
    assert m.limit_grip_command(5.0) == 5.0
    assert [e.reason for e in m.events] == [StopReason.FORCE_CEILING]
    # ... and the grip controller alone never asks for more either, whatever the setpoint
    limits = ForceLimitParams(min_n=1.0, max_n=30.0, ceiling_n=30.0)
    ctrl = GripForceController(GripPidParams(), limits, SlipParams(), 0.1)
    assert max(ctrl.step(500.0, 0.0).force_n for _ in range(50)) <= limits.ceiling_n


def test_measured_force_above_the_ceiling_stops_and_opens():
    m = monitor()
    m.check_measured_force(np.array([12.0, m.force.ceiling_n - 0.1]))
    with pytest.raises(SafetyStop) as stop:
        m.check_measured_force(np.array([12.0, m.force.ceiling_n + 0.5]))  # one pad is enough
    assert stop.value.reason is StopReason.FORCE_CEILING
    assert stop.value.reason.opens_gripper
    assert not StopReason.OBJECT_LOST.opens_gripper  # losing the object: stop, keep holding


# ----------------------------------------------------------------------------- perception


def test_object_lost_for_k_consecutive_frames_stops():
    m = monitor(object_lost_frames=3)
    for visible in (False, False, True, False, False):  # a sighting resets the count
        m.update_object_visibility(visible)
    with pytest.raises(SafetyStop) as stop:
        m.update_object_visibility(False)
    assert stop.value.reason is StopReason.OBJECT_LOST
    assert "3 consecutive" in stop.value.detail


def test_stale_observation_stops():
    m = monitor(stale_observation_s=0.25)
    m.check_observation(stamp_s=10.0, now_s=10.2)
    with pytest.raises(SafetyStop) as stop:
        m.check_observation(stamp_s=10.0, now_s=10.3, what="cam1 frame")
    assert stop.value.reason is StopReason.STALE_OBSERVATION
    assert "cam1 frame is 300 ms old" in str(stop.value)
    with pytest.raises(SafetyStop):
        m.check_observation(stamp_s=float("nan"), now_s=10.0)
