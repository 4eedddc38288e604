"""The Fragile Cup world (sim/tasks/fragile_cup.py): its scene, the gentle demonstrator, the
crush in its judge, and the recorder's every-physics-step grip watch on real demonstrations."""

from __future__ import annotations

import numpy as np
import pytest

from sim import demo_judge
from sim.config import SimConfig
from sim.judge import Trial, TrialLog
from sim.scenes import build_scene
from sim.tasks import fragile_cup, load_world

CFG = SimConfig(distractors=(2, 2))


@pytest.fixture(scope="module")
def scene():
    return build_scene("fragile_cup", np.random.default_rng(3), CFG)


def test_world_entries_and_scene(scene):
    w = load_world("fragile_cup")
    assert w.crush_n == fragile_cup.CRUSH_N
    assert load_world("stack").crush_n is None  # only a fragile world pays for the per-step watch
    assert [o.name for o in scene.objects[:2]] == ["red paper cup", "pink box"]
    assert scene.manipulated.mass_kg <= 0.030  # issue 14: a light cup
    assert scene.place_on == "pink box"
    assert fragile_cup.GRIP_FORCE_N[1] < fragile_cup.CRUSH_N  # the demonstrations never crush it


def _trial(scene, peak_n: float, stop: str | None = None) -> Trial:
    """A clean pick-and-place onto the box, gripped at ``peak_n`` at its hardest."""
    start = np.stack([np.eye(4), np.eye(4)])
    start[0][:3, 3] = scene.manipulated.pos
    start[1][:3, 3] = scene.object("pink box").pos
    final = start.copy()
    box = scene.object("pink box")
    final[0][:3, :3] = final[1][:3, :3] = np.eye(3)
    final[1][:3, 3] = box.pos
    final[0][:3, 3] = [box.pos[0], box.pos[1], box.pos[2] + box.top_z_offset + scene.manipulated.top_z_offset]
    log = TrialLog(cup_start=start[0], context_start=start[1:], carried=True, max_lift_m=0.06, samples=40,
                   peak_grip_n=peak_n)
    return Trial(scene, final, log, stop, completed=True, released=True, still_held=False)


def test_judge_fails_a_crushed_cup_however_it_ended(scene):
    gentle = fragile_cup.judge(_trial(scene, 2.5))
    assert gentle["outcome"] == "success", gentle["reason"]
    assert gentle["grip"] == {"peak_n": 2.5, "crush_n": fragile_cup.CRUSH_N, "crushed": False}
    crushed = fragile_cup.judge(_trial(scene, 6.2))
    assert crushed["outcome"] == "process_failure"
    assert crushed["reason"].startswith("crushed: a pad pressed the cup with 6.2 N")
    assert crushed["placed"]["success"]  # it did end on the box: the crush alone fails it
    stopped = fragile_cup.judge(_trial(scene, 6.2, stop="grip force 31 N over the 30 N ceiling"))
    assert stopped["reason"].startswith("safety stop")


def test_gentle_demonstrations_succeed_below_the_crush_force():
    for i in range(2):
        r = demo_judge.judge_demonstration("fragile_cup", i, 3000 + i)
        assert r["outcome"] == "success", r["reason"]
        # the squeeze (1.5-3 N) plus the touch: a real reading, under the threshold
        assert fragile_cup.GRIP_FORCE_N[0] < r["grip"]["peak_n"] < fragile_cup.CRUSH_N


def test_a_hard_squeeze_is_caught_as_a_crush(monkeypatch):
    """The same demonstration squeezing at Stack's 6-8 N: the recorder's grip watch sees it and
    the judge fails it, with the force in its reason."""
    monkeypatch.setattr(fragile_cup, "GRIP_FORCE_N", (6.0, 8.0))
    r = demo_judge.judge_demonstration("fragile_cup", 0, 3000)
    assert r["outcome"] == "process_failure"
    assert r["reason"].startswith("crushed")
    assert r["grip"]["peak_n"] > 6.0 and r["grip"]["crushed"]


class LiftAndLetGo:
    """Stands in for a frozen export: squeeze at ``force_n``, lift the cup 1 cm a step through
    two chunks, lower it, then let go (force 0)."""

    def __init__(self, force_n: float) -> None:
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="none", n_obs_steps=2, horizon=8, n_action_steps=4)
        self.force_n, self.calls = force_n, 0

    def predict(self, window, seed=0):
        k, self.calls = self.calls, self.calls + 1
        a = np.zeros((4, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = self.force_n if k <= 3 else 0.0
        if 1 <= k <= 3:
            a[:, 2] = 0.01 if k < 3 else -0.015
        return a

    def actions_to_poses(self, T_now, actions):
        from pipeline.actions import actions_to_poses

        return actions_to_poses(T_now, actions, "relative")


@pytest.mark.parametrize("force_n, crushed", [(2.5, False), (7.0, True)])
def test_a_closed_loop_trial_is_judged_by_its_grip(force_n, crushed):
    """Through stages.evaluate.run_trial with the params entry: the grasp closes at the policy's
    own force (close_min_n 0), the robot's world watches every physics step, and the trial
    keeps the judge's grip figure: a gentle squeeze is no crush, a hard one is."""
    from deploy.config import DeployParams
    from deploy.evaluation_params import EvaluateParams
    from pipeline.tasks import task_spec
    from stages.evaluate import run_trial

    t = run_trial("fragile_cup", LiftAndLetGo(force_n), 103_000, EvaluateParams(trials=1, max_trial_s=8.0,
                  video=False), DeployParams(), spec=task_spec("fragile_cup"))
    assert f"grasp closed at {force_n:.1f} N" in t["events"], t["events"]
    assert t["grip"]["crushed"] is crushed, t["grip"]
    if crushed:
        assert t["outcome"] == "process_failure" and t["reason"].startswith("crushed"), t["reason"]
    else:
        assert 1.0 < t["grip"]["peak_n"] < fragile_cup.CRUSH_N and not t["reason"].startswith("crushed")
