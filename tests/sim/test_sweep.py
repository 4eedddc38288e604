"""The Sweep world (sim/tasks/sweep.py): its scene's ranges, its truth judge on hand-made trials
(a success and each failure), a real demonstration judged by it, and its robot-side params
entry (tests/sim/fixtures/sweep_task.yaml, the one docs/own-task.md shows)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from sim.config import SimConfig
from sim.judge import Trial, TrialLog
from sim.scenes import build_scene
from sim.tasks import load_world
from sim.tasks import sweep
from tests.sim.conftest import assert_trials_apart_from_demos, yaw_pose

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = Path(__file__).parent / "fixtures" / "sweep_task.yaml"
CFG = SimConfig(distractors=(2, 2))


@pytest.fixture(scope="module")
def scene():
    return build_scene("sweep", np.random.default_rng(7), CFG)


def _trial(scene, block_move=0.15, block_angle_deg=0.0, head=None, held=True, carried=True, completed=True,
           stop=None, collision_n=0.0) -> Trial:
    """A finished sweep: the block moved ``block_move`` at ``block_angle_deg`` to the intended
    direction; ``head``: the head's (t, low z, along) series (default a steady low 18 cm push)."""
    d = sweep.push_direction(scene)
    a = math.radians(block_angle_deg)
    moved = np.array([d[0] * math.cos(a) - d[1] * math.sin(a), d[0] * math.sin(a) + d[1] * math.cos(a)])
    b0 = np.array(scene.object("red block").pos[:2])
    start = np.stack([yaw_pose(scene.manipulated.pos), yaw_pose((*b0, 0.02))])
    final = np.stack([yaw_pose((*(b0 + d * 0.1), 0.09)), yaw_pose((*(b0 + moved * block_move), 0.02))])
    if head is None:  # lowered, pushed 18 cm at 5 mm, raised
        head = [(0.05 * i, 0.06, 0.0) for i in range(5)]
        head += [(0.25 + 0.05 * i, 0.005, 0.18 * i / 20) for i in range(21)]
        head += [(1.3 + 0.05 * i, 0.05, 0.18) for i in range(5)]
    log = TrialLog(cup_start=start[0], context_start=start[1:], carried=carried, collision_n=collision_n,
                   max_lift_m=0.08, samples=len(head), extra={"head": head})
    return Trial(scene, final, log, stop, completed, released=not held, still_held=held,
                 movable_context=sweep.MOVABLE_CONTEXT)


def test_world_entries_and_scene(scene):
    w = load_world("sweep")
    assert w.prompts.manipulated == "brown broom" and w.prompts.context == ("red block", "white marker")
    assert w.movable_context == ("red block",)
    assert [o.name for o in scene.objects] == ["brown broom", "red block", "white marker"]
    assert sweep.PUSH_M[0] <= scene.extra["push_m"] <= sweep.PUSH_M[1]
    # the broom stands on its bristle plates; thin geoms need speculative contacts
    assert scene.manipulated.pos[2] == pytest.approx(-sweep.HEAD_BOTTOM)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
    assert model.geom("broom_bristle_front").size[1] == pytest.approx(0.001)


def test_scenes_draw_every_direction_and_keep_the_path_in_view():
    from sim.clutter import in_view

    phis = []
    for seed in range(40):
        layout = sweep.scene(np.random.default_rng(seed), CFG)
        phi, push = layout.extra["push_dir_rad"], layout.extra["push_m"]
        b0 = np.array(layout.objects[1].pos[:2])
        end = b0 + push * np.array([math.cos(phi), math.sin(phi)])
        assert in_view(CFG, (*end, 0.0)) and in_view(CFG, (*b0, 0.0))
        # the goal marker shows the direction: on the push's line, MARKER_AHEAD_M past its end, in view
        marker = np.array(layout.objects[2].pos[:2])
        np.testing.assert_allclose(marker, end + sweep.MARKER_AHEAD_M * (end - b0) / push, atol=1e-9)
        assert in_view(CFG, (*marker, 0.0)) and layout.objects[2].pos[2] - sweep.MARKER_HALF_HEIGHT == 0.0
        # the broom stands clear of the block's path
        broom = np.array(layout.objects[0].pos[:2])
        t = np.clip((broom - b0) @ (end - b0) / push ** 2, 0, 1)
        assert np.linalg.norm(broom - (b0 + t * (end - b0))) > 0.06
        phis.append(phi)
    # headings in every quadrant
    assert {int((p + math.pi) // (math.pi / 2)) for p in phis} == {0, 1, 2, 3}
    with pytest.raises(ValueError, match="no scene variants"):
        sweep.scene(np.random.default_rng(0), CFG, "heavy")


def test_stroke_finds_the_longest_low_advance_and_its_backtrack():
    low, high = 0.005, 0.05
    head = [(0, high, 0.0), (1, low, 0.0), (2, low, 0.05), (3, low, 0.03), (4, low, 0.12), (5, high, 0.12),
            (6, low, 0.12), (7, low, 0.14)]
    s = sweep.stroke(head)
    assert s["advance_m"] == pytest.approx(0.12) and s["backtrack_m"] == pytest.approx(0.02)
    assert (s["t0"], s["t1"]) == (1, 4)
    assert sweep.stroke([(0, high, 0.0), (1, high, 0.3)])["advance_m"] == 0.0


def test_judge_success(scene):
    r = sweep.judge(_trial(scene))
    assert r["outcome"] == "success", r["reason"]
    assert r["block"]["moved_m"] == pytest.approx(0.15) and r["block"]["angle_deg"] == pytest.approx(0.0, abs=1e-6)
    # 25 deg off is still within the cone
    assert sweep.judge(_trial(scene, block_angle_deg=25))["outcome"] == "success"


@pytest.mark.parametrize("kw,why", [
    ({"block_angle_deg": 50}, "at 50 deg"),
    ({"block_move": 0.06}, "moved 6 cm"),
    ({"block_angle_deg": 180}, "at 180 deg"),
])
def test_judge_outcome_failures(scene, kw, why):
    r = sweep.judge(_trial(scene, **kw))
    assert r["outcome"] == "outcome_failure" and why in r["reason"]


def _lifted_mid_push():
    head = [(0.05 * i, 0.005, 0.06 * i / 10) for i in range(11)]
    head += [(0.6, 0.04, 0.07)]  # the head came up mid-push
    return head + [(0.65 + 0.05 * i, 0.005, 0.08 + 0.06 * i / 10) for i in range(11)]


@pytest.mark.parametrize("kw,why", [
    ({"stop": "force limit"}, "safety stop"),
    ({"collision_n": 80.0}, "collision"),
    ({"carried": False}, "never picked up"),
    ({"held": False}, "drop"),
    ({"head": _lifted_mid_push()}, "no coherent sweep"),
    ({"head": [(0.05 * i, 0.005, 0.01 * (i if i < 10 else 20 - i) + 0.005 * max(i - 20, 0)) for i in range(60)]},
     "no coherent sweep"),  # forward 10 cm, back 10 cm, forward again: not steady
    ({"completed": False}, "never completed"),
])
def test_judge_process_failures(scene, kw, why):
    r = sweep.judge(_trial(scene, **kw))
    assert r["outcome"] == "process_failure" and why in r["reason"], r["reason"]


def test_judge_counts_a_moved_fixed_context_object_as_a_collision(scene):
    trial = _trial(scene)
    trial.movable_context = ()  # were the block not the task's to move, pushing it is a hit
    r = sweep.judge(trial)
    assert r["outcome"] == "process_failure" and "collision" in r["reason"]


def test_a_demonstration_sweeps_the_block_under_the_truth_judge():
    """One real demonstration (physics only, as the simulate stage runs it) succeeds."""
    from sim.demo_judge import judge_demonstration

    r = judge_demonstration("sweep", 0, 2000)
    assert r["outcome"] == "success", r["reason"]
    assert r["stroke"]["advance_m"] > sweep.STROKE_MIN_M and r["still_held"]
    assert r["collision_n"] < 40.0 and r["context_moved_m"] < 1e-6  # the fixed marker stayed put


def test_params_entry_validates_and_its_trial_seeds_are_disjoint(tmp_path):
    """The robot-side entry (not in params.yaml yet): valid TaskSpec, the world's prompts, and
    evaluation seeds apart from the demonstrations'; docs/own-task.md shows the same entry."""
    from pipeline.tasks import task_spec
    from sim.tasks import world_for

    entry = FIXTURE.read_text()
    assert entry.strip() in (ROOT / "docs" / "own-task.md").read_text()
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["tasks"] = yaml.safe_load(entry)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    spec = task_spec("sweep", path)
    assert spec.rotation == "yaw" and spec.heading_period_deg == 180 and spec.release == "hold"
    assert spec.grasp.below_top_m == 0.05 and spec.grasp.min_height_m == 0.08
    world_for("sweep", path)  # prompts agree with the world's
    assert_trials_apart_from_demos(spec)


def test_the_robot_world_records_the_head_for_the_judge():
    """A closed-loop trial's world (robot gripper) logs the broom head through the world's
    observe; a robot that never moves never picked the broom up."""
    from sim.robot_env import RobotWorld, truth_success

    world = RobotWorld("sweep", 202000, SimConfig(distractors=(1, 1), width=64, height=64))
    try:
        for _ in range(3):
            world.advance(0.05)
        head = world.log.extra["head"]
        assert len(head) == 3 and all(abs(low) < 0.003 for _, low, _ in head)  # standing on its bristles
        r = truth_success(world, None, completed=True)
        assert r["outcome"] == "process_failure" and "never picked up" in r["reason"]
    finally:
        world.close()


@pytest.mark.parametrize("seed", [202000, 202003])  # a circle fit of the cloud misses the axis by 9-11 mm here
def test_the_runners_top_grasp_lands_on_the_handle_from_a_rendered_cloud(seed):
    """The params entry's grasp (centre: top), planned by deploy.grasp from the broom's
    truth-masked depth in both rig cameras (the robot world's first frame), closes on the
    handle: near its axis (the visible half's centroid sits ~4 mm toward the cameras), between
    the head and the handle's top, the palm above the top."""
    from deploy.grasp import plan_grasp
    from pipeline.tasks import GraspSpec
    from sim.grippers import PALM_BOTTOM_Z
    from sim.robot_env import RobotWorld

    spec = GraspSpec(**yaml.safe_load(FIXTURE.read_text())["sweep"]["grasp"])
    world = RobotWorld("sweep", seed, SimConfig(distractors=(1, 1)))
    try:
        mujoco.mj_forward(world.model, world.data)
        _, depth, labels = world.renderer.render(world.data)
        cams = world.rig().cameras.values()
        pts = np.concatenate([cam.depth_to_points(depth[c], mask=labels[c] == 1, frame="world")
                              for c, cam in enumerate(cams)])
        T_broom = world.object_poses()[0]
    finally:
        world.close()
    grasp = plan_grasp(pts, spec).T_world_grasp[:3, 3]
    axis_off = np.linalg.norm(grasp[:2] - T_broom[:2, 3])
    top = T_broom[2, 3] + sweep.HANDLE_HALF
    assert axis_off < 0.006, axis_off
    assert T_broom[2, 3] + sweep.BAR_Z + 0.03 < grasp[2] < top - 0.02, (grasp[2], top)
    assert grasp[2] + PALM_BOTTOM_Z > top + 0.003  # the palm stops above the handle


@pytest.mark.parametrize("seed", [202000, 202003])
def test_the_prompts_colour_word_finds_the_whole_broom_in_a_rendered_frame(seed):
    """The classical masks key on the prompt's colour word: "brown" (params.yaml's colour table)
    takes in the handle and the head alike in both rig cameras of the robot world's first frame,
    and the broom is the largest brown blob (a cream handle on a black head was in no range)."""
    from pipeline.config import load_section
    from pipeline.masks.classical import ObjectTracker, colour_candidates, colour_words, hsv_video
    from sim.robot_env import RobotWorld

    p = load_section("masks", ROOT / "params.yaml").classical
    words = colour_words(sweep.PROMPTS.manipulated, p.colours)
    assert words == ["brown"]
    world = RobotWorld("sweep", seed, SimConfig(distractors=(3, 3)))
    try:
        mujoco.mj_forward(world.model, world.data)
        rgb, _, labels = world.renderer.render(world.data)
    finally:
        world.close()
    for c in range(len(rgb)):
        cand = colour_candidates(hsv_video(rgb[c][None], p.blur_px), [words], p)[0][0]
        mask = ObjectTracker(p).acquire(cand)
        truth = labels[c] == 1
        iou = (mask & truth).sum() / (mask | truth).sum()
        assert iou > 0.8, (c, iou)


class LiftThenRest:
    """Stands in for a frozen export: lift the broom 4 mm a step through the first chunks, then
    keep it still, gripping throughout (as the demonstrator does: a tool kept in hand). Chunks of
    8 actions, the default's length."""

    def __init__(self) -> None:
        from ocra_policy.config import PolicyConfig

        self.config = PolicyConfig(tactile="none", n_obs_steps=2, horizon=16, n_action_steps=8)
        self.calls = 0

    def predict(self, window, seed=0):
        a = np.zeros((8, 10), np.float32)
        a[:, 3:9] = [1, 0, 0, 0, 1, 0]
        a[:, 9] = 6.0
        if self.calls < 3:  # (the runner's first call may be a warm-up)
            a[:, 2] = 0.004
        self.calls += 1
        return a

    def actions_to_poses(self, T_now, actions):
        from pipeline.actions import actions_to_poses

        return actions_to_poses(T_now, actions, "relative")


def test_a_closed_loop_sweep_trial_ends_at_rest_and_keeps_the_judges_figures():
    """Through stages.evaluate.run_trial with the params entry: the handle grasp lifts the broom,
    the hold rule ends the trial once the plan rests (well before max_trial_s, the grip never
    drops), and the trial keeps the sweep judge's own figures (no push: no coherent sweep)."""
    from deploy.config import DeployParams
    from deploy.evaluation_params import EvaluateParams
    from pipeline.tasks import task_spec
    from stages.evaluate import run_trial

    spec = task_spec("sweep")
    t = run_trial("sweep", LiftThenRest(), 102_000, EvaluateParams(trials=1, max_trial_s=12.0, video=False),
                  DeployParams(), spec=spec)
    assert t["completed"] and any("the plan came to rest" in e for e in t["events"]), t["events"]
    assert t["sim_s"] < 12.0 and not t["released"]
    assert t["outcome"] == "process_failure" and "no coherent sweep" in t["reason"], t["reason"]
    assert t["block"]["moved_m"] < 0.01 and t["stroke"]["advance_m"] < 0.02
