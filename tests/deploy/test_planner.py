"""The planner's schedule: which chunk, from which observation, executes at which control step.

The policy here is a test double of the frozen export's predict(window, seed) interface (the
runner tests in tests/deploy/test_runner.py drive real perception and the simulated robot): its
chunk encodes the observation it was predicted from and each action's index in the grip force,
force = 100 * observation + index, so a plan shows exactly where it came from.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from deploy.config import HorizonParams
from deploy.control import ObjectToGripper
from deploy.planner import ChunkPlanner


class IndexedChunks:
    """predict() returns n_action_steps actions that hold still; sleeps `delays[call]` first."""

    def __init__(self, n_action_steps: int, delays=()) -> None:
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="none", n_obs_steps=2, horizon=16, n_action_steps=n_action_steps)
        self.delays, self.calls, self.seeds = list(delays), 0, []

    def predict(self, window, seed=0):
        k, self.calls = self.calls, self.calls + 1
        self.seeds.append(seed)
        if k < len(self.delays):
            time.sleep(self.delays[k])
        observed = float(window["obs"][-1][0])
        a = np.zeros((self.config.n_action_steps, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = 100.0 * observed + np.arange(self.config.n_action_steps)
        return a

    def actions_to_poses(self, T_now, actions):
        from pipeline.actions import actions_to_poses

        return actions_to_poses(T_now, actions, "relative")


def run_schedule(policy, steps: int, async_replan: bool = True, prefetch_from: float | None = None,
                 **horizon) -> list[tuple[int, int]]:
    """(observation, action index) of each control step's target, the way the runner drives it;
    ``prefetch_from``: an observation pushed before step 0, the first chunk prefetched from it
    (the runner's grasp settle)."""
    o2g = ObjectToGripper(np.eye(4))
    o2g.record_grasp(np.eye(4), np.eye(4))
    planner = ChunkPlanner(policy, o2g, HorizonParams(**horizon), rate_hz=10.0, data_fps=20.0, seed=7,
                           async_replan=async_replan)
    used = []
    try:
        if prefetch_from is not None:
            planner.push({"obs": np.array([prefetch_from], np.float32)}, np.eye(4))
            planner.prefetch()
        for step in range(steps):
            planner.step = step
            planner.push({"obs": np.array([step], np.float32)}, np.eye(4))
            force = planner.next_target().grip_force_n
            used.append((int(force // 100), int(round(force % 100))))
    finally:
        planner.close()
    assert len(planner.wait_ms) == steps
    return used


def test_lead_one_replans_the_step_before_the_plan_runs_out():
    # 8-action chunks, one action per control step (playback 0.5 of 20 fps at 10 Hz)
    used = run_schedule(IndexedChunks(8), 16, replan_lead_steps=1)
    # the first chunk is predicted synchronously at step 0 and used whole; the next is observed
    # at step 7 and spliced in at step 8 from its action 1: 7 actions per chunk from then on
    assert used[:8] == [(0, i) for i in range(8)]
    assert used[8:15] == [(7, i) for i in range(1, 8)]
    assert used[15:] == [(14, 1)]


def test_a_longer_lead_starts_the_prediction_as_the_chunk_starts():
    # lead 4 on 8-action chunks: from the second chunk on each prediction starts the step its
    # predecessor is spliced in, and the four actions that ran meanwhile are skipped
    used = run_schedule(IndexedChunks(8), 14, replan_lead_steps=4, max_lead_fraction=0.5)
    assert used[:8] == [(0, i) for i in range(8)]  # the first, synchronous chunk, whole
    assert used[8:12] == [(4, 4), (4, 5), (4, 6), (4, 7)]
    assert used[12:] == [(8, 4), (8, 5)]


def _lead(n_action_steps: int, async_replan: bool = True, **horizon) -> tuple[int, int]:
    planner = ChunkPlanner(IndexedChunks(n_action_steps), ObjectToGripper(np.eye(4)), HorizonParams(**horizon),
                           rate_hz=10.0, data_fps=20.0, async_replan=async_replan)
    return planner.lead, planner.execute_steps


def test_the_lead_takes_at_most_max_lead_fraction_and_half_a_chunk():
    assert _lead(8, replan_lead_steps=2) == (2, 8)  # the default quarter of 8 steps
    assert _lead(4, replan_lead_steps=2) == (1, 4)  # ... of 4 steps; at least one
    assert _lead(4, replan_lead_steps=3, max_lead_fraction=0.5) == (2, 4)  # never over half
    assert _lead(8, replan_lead_steps=3, execute_steps=2, max_lead_fraction=0.5) == (2, 2)
    assert _lead(4, async_replan=False, replan_lead_steps=3) == (0, 4)


@pytest.mark.parametrize("lead", [1, 2, 4])
def test_the_schedule_does_not_depend_on_how_long_a_prediction_takes(lead):
    """Slow predictions (each longer than the loop's steps here) are waited for at their planned
    step, never spliced later: the targets, and the seeds each chunk was drawn with, match the
    instant policy's step for step."""
    fast, slow = IndexedChunks(8), IndexedChunks(8, delays=[0.0, 0.05, 0.0, 0.08, 0.02, 0.05])
    horizon = {"replan_lead_steps": lead, "max_lead_fraction": 0.5}
    assert run_schedule(fast, 20, **horizon) == run_schedule(slow, 20, **horizon)
    assert fast.seeds == slow.seeds and len(fast.seeds) >= 3


def test_a_prefetched_first_chunk_is_used_whole_and_the_schedule_goes_on_as_before():
    """The first chunk predicted in the background from the grasp's settle (observation -1):
    step 0 splices all of it, with the seed the synchronous first chunk had; every later chunk
    comes from the same observation and step as without the prefetch, however slow."""
    for policy in (IndexedChunks(8), IndexedChunks(8, delays=[0.08, 0.05])):
        used = run_schedule(policy, 16, prefetch_from=-1.0, replan_lead_steps=1)
        assert used[:8] == [(-1, i) for i in range(8)]
        assert used[8:] == run_schedule(IndexedChunks(8), 16, replan_lead_steps=1)[8:]
        assert policy.seeds[0] == 7 and policy.calls == 3
    # synchronous re-planning has no background worker: nothing is prefetched
    sync = IndexedChunks(4)
    assert run_schedule(sync, 5, async_replan=False, prefetch_from=-1.0)[0] == (0, 0)


def test_synchronous_planning_executes_whole_chunks():
    used = run_schedule(IndexedChunks(4), 9, async_replan=False)
    assert used == [(0, 0), (0, 1), (0, 2), (0, 3), (4, 0), (4, 1), (4, 2), (4, 3), (8, 0)]


class PausableChunks(IndexedChunks):
    """IndexedChunks whose predict takes a pause point, as the frozen export's does: it calls it
    once, says so, and then returns."""

    def __init__(self, n_action_steps: int) -> None:
        super().__init__(n_action_steps)
        import threading

        self.past_pause = threading.Event()

    def predict(self, window, seed=0, pause_point=None):
        if pause_point is not None:
            pause_point()
            self.past_pause.set()
        return super().predict(window, seed)


def _thread_planner(policy) -> ChunkPlanner:
    o2g = ObjectToGripper(np.eye(4))
    o2g.record_grasp(np.eye(4), np.eye(4))
    return ChunkPlanner(policy, o2g, HorizonParams(replan_lead_steps=1, prediction_worker="thread"),
                        rate_hz=10.0, data_fps=20.0)


def _held_step(planner: ChunkPlanner, step: int):
    """One control step as the runner holds it (the release, step_done, is the caller's)."""
    planner.step = step
    planner.step_started()
    planner.push({"obs": np.array([step], np.float32)}, np.eye(4))
    return planner.next_target()


def test_a_background_prediction_waits_while_a_control_step_runs():
    policy = PausableChunks(8)
    planner = _thread_planner(policy)
    try:
        for step in range(8):  # the first chunk (synchronous: no pause point) runs out at step 7
            _held_step(planner, step)
            if step < 7:
                planner.step_done()
        assert planner._pending is not None  # started at step 7, inside the step
        assert not policy.past_pause.wait(0.3)  # held at its pause point while the step runs
        planner.step_done()
        assert policy.past_pause.wait(10.0)
        assert _held_step(planner, 8).grip_force_n == 700 + 1  # observed at step 7, from its action 1
    finally:
        planner.close()


def test_a_step_that_waits_for_a_late_chunk_lets_the_worker_run():
    planner = _thread_planner(PausableChunks(8))
    try:  # held through every step, never released: the splice must not deadlock
        targets = [_held_step(planner, step) for step in range(9)]
        assert targets[-1].grip_force_n == 700 + 1
    finally:
        planner.close()


def test_planned_speed_is_measured_at_every_step_of_short_chunks():
    """4-action chunks leave no plan ahead on each chunk's last step: the speed then comes from
    the step just taken, so the hold rule's rest count is not reset there (deploy/release.py)."""
    o2g = ObjectToGripper(np.eye(4))
    o2g.record_grasp(np.eye(4), np.eye(4))
    planner = ChunkPlanner(IndexedChunks(4), o2g, HorizonParams(replan_lead_steps=1), rate_hz=10.0, data_fps=20.0)
    speeds, empty = [], 0
    try:
        for step in range(12):
            planner.step = step
            planner.push({"obs": np.array([step], np.float32)}, np.eye(4))
            target = planner.next_target()
            empty += not planner.plan
            speeds.append(planner.planned_speed(target))
    finally:
        planner.close()
    assert empty >= 2  # the case this is about did occur
    assert speeds == [0.0] * 12  # the chunks hold still: at rest at every step, never unknown
