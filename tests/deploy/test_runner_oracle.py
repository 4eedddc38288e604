"""The whole loop with scripted stand-ins for a trained policy that read only the observation
window (clouds and state): perception's pre-grasp, the force-controlled grasp, the offset, the
receding horizon and the release do not stand between a good policy and success, for one pick
(Stack) and for two (Texture Sort)."""

from __future__ import annotations

import numpy as np


class OraclePolicy:
    """Perception-only scripted stand-in for a trained policy: lift, carry over the target's cloud,
    lower onto it, let go (only the observation window: clouds + state)."""

    def __init__(self, target_label=2, n_action_steps=8, carry_z=0.16, speed=0.012):
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="none", n_obs_steps=2, horizon=16, n_action_steps=n_action_steps)
        self.label, self.carry_z, self.v = target_label, carry_z, speed
        self.bottom = None
        self.phase = "lift"

    def predict(self, window, seed=0):
        pc = np.asarray(window["observation.point_cloud"][-1])
        s = np.asarray(window["observation.state"][-1], float)
        p = s[:3].copy()
        cup = pc[np.rint(pc[:, 3]) == 1, :3]
        tgt = pc[np.rint(pc[:, 3]) == self.label, :3]
        if self.bottom is None:
            self.bottom = p[2] - (cup[:, 2].min() if len(cup) else 0.0)
        if len(tgt):
            self.goal_xy = tgt[:, :2].mean(0) + [0, 0.01]
            self.top = np.percentile(tgt[:, 2], 95)
        a = np.zeros((self.config.n_action_steps, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = 6.0
        q = p.copy()
        for k in range(len(a)):
            d = np.zeros(3)
            if self.phase == "lift":
                d[2] = min(self.v, self.carry_z - q[2])
                if self.carry_z - q[2] < 1e-3:
                    self.phase = "carry"
            elif self.phase == "carry":
                e = self.goal_xy - q[:2]
                n = np.linalg.norm(e)
                d[:2] = e if n < self.v else e / n * self.v
                if n < 2e-3:
                    self.phase = "place"
            elif self.phase == "place":
                z_goal = self.top + self.bottom + 0.004
                d[2] = max(-self.v * 0.6, z_goal - q[2])
                if abs(z_goal - q[2]) < 1e-3:
                    self.phase = "release"
            else:
                a[k, 9] = 0.0
            a[k, :3] = d
            q = q + d
        return a

    def actions_to_poses(self, T_now, actions):
        from pipeline.actions import actions_to_poses

        return actions_to_poses(T_now, actions, "relative")


def test_a_good_policy_stacks_the_cup_through_the_whole_loop():
    """The loop itself (perception-only pre-grasp, force-controlled grasp, offset, receding
    horizon, release) does not stand between a good policy and success."""
    from deploy.config import DeployParams
    from deploy.evaluation_params import EvaluateParams
    from stages.evaluate import run_trial

    t = run_trial("stack", OraclePolicy(2), 100_003, EvaluateParams(trials=1, max_trial_s=20.0), DeployParams())
    assert t["outcome"] == "success", t
    assert t["completed"] and any("released" in e for e in t["events"])


class SortingOracle(OraclePolicy):
    """The oracle, one target per pick: once it has let go and the object it is handed is far
    from where it put the last one, the next pick (the next target label) starts."""

    def __init__(self, labels):
        super().__init__(labels[0], carry_z=0.17)
        self.labels, self.pick = list(labels), 0

    def predict(self, window, seed=0):
        s = np.asarray(window["observation.state"][-1], float)
        if self.phase == "release" and np.linalg.norm(s[:2] - self.goal_xy) > 0.05:
            self.pick += 1
            self.label, self.phase, self.bottom = self.labels[self.pick], "lift", None
        return super().predict(window, seed)


def test_two_picks_sort_both_prisms_through_the_whole_loop():
    """tasks.texture_sort.picks: 2: after the first release the runner perceives, grasps and
    carries the prism the prompt's place word names then, and the trial completes with the second."""
    from deploy.config import DeployParams
    from deploy.evaluation_params import EvaluateParams
    from sim.tasks import texture_sort
    from stages.evaluate import run_trial

    seed = 100_001
    front = texture_sort.trial_variant(seed).split("/")[0]
    labels = [2, 3] if front == "hex" else [3, 2]  # white tray: the hexagon's side
    oracle = SortingOracle(labels)
    t = run_trial("texture_sort", oracle, seed, EvaluateParams(trials=1, max_trial_s=20.0), DeployParams())
    assert t["outcome"] == "success", t
    assert oracle.pick == 1 and t["completed"] and t["released"]
    assert sum("released" in e for e in t["events"]) == 2 and any(e == "pick 2 of 2" for e in t["events"])
