"""A trial's trace saves and loads, also for a trial that stopped before its first control step."""

from __future__ import annotations

import numpy as np

from deploy.trace import TrialTrace, trace_path


def test_a_trace_without_control_steps_saves_and_loads(tmp_path):
    trace = TrialTrace()
    trace.event(0, "stop: object_lost: the manipulated object is not seen at the start")
    path = trace.save(trace_path(tmp_path / "trial_00.mp4"))
    back = TrialTrace.load(path)
    assert back.step == [] and back.events == [(0, trace.events[0][1])]
    assert np.asarray(back.measured_normal_n).size == 0
