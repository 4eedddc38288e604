"""The Scoop world (sim/tasks/scoop.py, sim/scoop_lift.py): its scene's ranges, what counts as
the ball in the bowl, its truth judge on hand-made trials (a success and each failure), real
demonstrations judged by it, the raise's tip back, and its params.yaml entry."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from sim.config import SimConfig
from sim.judge import Trial, TrialLog
from sim.scenes import build_scene
from sim.tasks import load_world, scoop
from tests.sim.conftest import assert_trials_apart_from_demos, yaw_pose

CFG = SimConfig(distractors=(2, 2))


@pytest.fixture(scope="module")
def scene():
    return build_scene("scoop", np.random.default_rng(7), CFG)



def _in_bowl(T_scoop: np.ndarray, y: float = 0.02) -> np.ndarray:
    """A ball's centre resting on the base, ``y`` into the bowl from the handle's plane."""
    return T_scoop[:3, :3] @ np.array([0.0, y, scoop.BASE_Z + scoop.WALL + scoop.BALL_RADIUS]) + T_scoop[:3, 3]


def _trial(scene, ball=None, held=True, carried=True, completed=True, stop=None, collision_n=0.0) -> Trial:
    """A finished scoop; ``ball``: the (t, height, in bowl, off axis) series (default: on the
    plate for a second, then lifted 10 cm in the bowl for 1.5 s)."""
    if ball is None:
        ball = [(0.1 * i, 0.0, False, 0.05) for i in range(10)]
        ball += [(1.0 + 0.1 * i, 0.1 * min(i, 5) / 5, True, 0.05) for i in range(21)]
    T_scoop = yaw_pose((0.0, 0.0, 0.2))
    final = np.stack([T_scoop, yaw_pose(_in_bowl(T_scoop)), yaw_pose(scene.objects[2].pos)])
    start = np.stack([yaw_pose(scene.objects[1].pos), yaw_pose(scene.objects[2].pos)])
    log = TrialLog(cup_start=yaw_pose(scene.manipulated.pos), context_start=start, carried=carried,
                   collision_n=collision_n, max_lift_m=0.1, samples=len(ball), extra={"ball": ball})
    return Trial(scene, final, log, stop, completed, released=not held, still_held=held,
                 movable_context=scoop.MOVABLE_CONTEXT)


def test_world_entries_and_scene(scene):
    w = load_world("scoop")
    assert w.prompts.manipulated == "brown scoop" and w.prompts.context == ("red ball", "white plate")
    assert w.movable_context == ("red ball",)
    assert [o.name for o in scene.objects] == ["brown scoop", "red ball", "white plate"]
    assert scene.place_on == "red ball"
    # the scoop stands on its base; thin geoms need speculative contacts
    assert scene.manipulated.pos[2] == pytest.approx(-scoop.BASE_BOTTOM)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
    assert model.geom("scoop_base").size[2] == pytest.approx(0.001)
    assert sum(model.geom(i).name.startswith("plate_rim") for i in range(model.ngeom)) == scoop.RIM_SEGMENTS
    # the ball rests on the plate, the scoop is one free body of its parts' masses
    plate_top = 2 * scoop.PLATE_HALF_HEIGHT
    assert scene.objects[1].pos[2] == pytest.approx(plate_top + scoop.BALL_RADIUS)
    assert model.body_mass[model.body("scoop").id] == pytest.approx(scoop.SCOOP_MASS)


def test_scenes_put_the_ball_by_the_rim_and_the_scoop_beyond_the_plate_in_view():
    """The ball on the line from the plate's centre, the scoop past the plate's edge on the
    other side, facing the ball give or take, the direction away from the cameras."""
    from sim.clutter import in_view

    phis = []
    for seed in range(40):
        layout = scoop.scene(np.random.default_rng(seed), CFG)
        phi = layout.extra["scoop_dir_rad"]
        d = np.array([math.cos(phi), math.sin(phi)])
        sc, ball, plate = (np.array(o.pos[:2]) for o in layout.objects)
        rho = (ball - plate) @ d
        assert scoop.BALL_FROM_CENTRE_M[0] - 1e-9 <= rho <= scoop.BALL_FROM_CENTRE_M[1] + 1e-9
        assert np.linalg.norm(ball - plate - rho * d) < 1e-9  # on the line from the centre
        # the bowl stands clear of the plate, on the far side of its centre, in view
        bowl = np.array(scoop.bowl_xy(*sc, layout.objects[0].yaw))
        assert np.linalg.norm(bowl - plate) > scoop.PLATE_RADIUS + scoop.BOWL_HALF[0]
        assert (sc - plate) @ d < -scoop.PLATE_RADIUS
        assert in_view(CFG, (*sc, 0.0), margin=0.06) and in_view(CFG, (*plate, 0.0), margin=0.06)
        # its open side (body +y) faces the ball within the drawn noise
        heading = layout.objects[0].yaw + math.pi / 2
        off = (heading - phi + math.pi) % (2 * math.pi) - math.pi
        assert abs(off) <= scoop.HEADING_NOISE_RAD + 1e-9
        phis.append(phi)
    # away from the cameras, either side of straight ahead (the in-view checks keep about +-18 deg
    # of the drawn +-60: the scoop stands 15-18 cm past the plate's centre)
    assert all(scoop.SCOOP_DIR_RAD[0] <= p <= scoop.SCOOP_DIR_RAD[1] for p in phis)
    assert min(phis) < math.pi / 2 - 0.15 and max(phis) > math.pi / 2 + 0.15
    with pytest.raises(ValueError, match="no scene variants"):
        scoop.scene(np.random.default_rng(0), CFG, "deep")


def test_ball_in_bowl_is_between_the_walls_over_the_base():
    T = yaw_pose((0.1, -0.05, 0.2), yaw=0.7)
    assert scoop.ball_in_bowl(T, _in_bowl(T, 0.02))
    assert scoop.ball_in_bowl(T, _in_bowl(T, 0.06))  # at the open front, still over the base
    assert not scoop.ball_in_bowl(T, _in_bowl(T, 0.09))  # past the front edge
    assert not scoop.ball_in_bowl(T, _in_bowl(T, 0.02) + T[:3, 0] * 0.04)  # beyond a side wall
    assert not scoop.ball_in_bowl(T, _in_bowl(T, 0.02) - np.array([0, 0, 0.03]))  # under the base
    assert not scoop.ball_in_bowl(T, _in_bowl(T, 0.02) + np.array([0, 0, 0.04]))  # far above it


def test_lifted_in_bowl_needs_the_whole_last_second():
    up = [(1.0 + 0.1 * i, 0.08, True, 0.0) for i in range(15)]
    assert scoop.lifted_in_bowl(up)["success"]
    assert scoop.lifted_in_bowl(up)["held_s"] == pytest.approx(1.4)
    dipped = up[:-3] + [(up[-3][0], 0.04, True, 0.0)] + up[-2:]  # 4 cm up, 0.2 s before the end
    assert not scoop.lifted_in_bowl(dipped)["success"]
    out = up[:-1] + [(up[-1][0], 0.08, False, 0.0)]
    assert not scoop.lifted_in_bowl(out)["success"] and scoop.lifted_in_bowl(out)["held_s"] == 0.0
    assert not scoop.lifted_in_bowl(up[:5])["success"]  # the trial itself was shorter than a second
    assert not scoop.lifted_in_bowl([])["success"]


def test_judge_success(scene):
    r = scoop.judge(_trial(scene))
    assert r["outcome"] == "success", r["reason"]
    assert r["lifted"]["min_height_m"] == pytest.approx(0.1)
    from stages.evaluate import (
        JUDGE_FIGURES,  # what a trial keeps of them in trials.json
    )

    kept = {k: r[k] for k in JUDGE_FIGURES if k in r}
    assert set(kept) == {"lifted", "ball_off_plate", "ball_max_height_m"} and json.loads(json.dumps(kept)) == kept


@pytest.mark.parametrize("ball,why", [
    ([(0.1 * i, 0.0, False, 0.05) for i in range(30)], "not in the bowl"),  # never scooped
    ([(0.1 * i, 0.03, True, 0.05) for i in range(30)], "in the bowl 3.0 cm above"),  # too low
])
def test_judge_outcome_failures(scene, ball, why):
    r = scoop.judge(_trial(scene, ball=ball))
    assert r["outcome"] == "outcome_failure" and why in r["reason"], r["reason"]


@pytest.mark.parametrize("kw,why", [
    ({"stop": "force limit"}, "safety stop"),
    ({"collision_n": 80.0}, "collision"),
    ({"carried": False}, "never picked up"),
    ({"held": False}, "drop"),
    ({"ball": [(0.1 * i, -0.006 if i > 5 else 0.0, False, 0.05 + 0.01 * i) for i in range(30)]},
     "pushed off the plate"),
    ({"completed": False}, "never completed"),
])
def test_judge_process_failures(scene, kw, why):
    r = scoop.judge(_trial(scene, **kw))
    assert r["outcome"] == "process_failure" and why in r["reason"], r["reason"]


@pytest.mark.parametrize("index", [0, 3])
def test_a_demonstration_scoops_the_ball_under_the_truth_judge(index):
    """Real demonstrations (physics only, as the simulate stage runs them) succeed: the ball
    in the bowl, held up through the last second."""
    from sim.demo_judge import judge_demonstration

    r = judge_demonstration("scoop", index, 5000 + index)
    assert r["outcome"] == "success", r["reason"]
    assert r["still_held"] and r["collision_n"] < 40.0 and not r["ball_off_plate"]
    assert r["lifted"]["held_s"] >= scoop.LAST_S and r["ball_max_height_m"] > 0.08


def test_the_raise_tips_the_bowl_back_about_its_back_edge():
    """The demonstrator's raise turns the hand about the across axis by the drawn angle, the
    front up, pivoting on the base's back edge: that edge stays where the plan puts it. (And the
    grasp it carries closed across the bowl.)"""
    from sim.contacts import PadForceReader
    from sim.demonstrator import hand_quat, quat_to_mat
    from sim.demos import SETTLE_S, _build

    w = load_world("scoop")
    sc, model, data, rngs = _build("scoop", 0, 5000, CFG, "demonstrator", w)
    pads = PadForceReader(model, sc.gripper.pad_geoms, sc.gripper.pad_sites, {})
    demo = w.demonstrator(sc, model, rngs["demo"], CFG.demonstrator, w.duration_s, pads)
    assert 8.0 <= math.degrees(demo._pitch_back) <= 12.0
    demo.reset(data)
    for _ in range(int(round(SETTLE_S / CFG.timestep))):
        demo.apply(0.0, data)
        mujoco.mj_step(model, data)
    t_raise, t_end = demo.t_start["raise"], demo.t_start["present"]
    t = 0.0
    while t < t_raise:
        demo.apply(t, data)
        mujoco.mj_step(model, data)
        t += CFG.timestep
    demo.apply(t_raise, data)
    d = demo._direction()
    R0 = quat_to_mat(data.mocap_quat[demo._mocap])
    # the fingers closed across the bowl: the hand's closing axis (its x) along the scoop's x
    assert abs(R0[:, 0] @ data.xmat[demo._cup_body].reshape(3, 3)[:, 0]) > 0.95
    v = R0.T @ d  # the direction in the (still level) hand
    demo.apply(t_end, data)
    R1 = quat_to_mat(data.mocap_quat[demo._mocap])
    assert math.degrees(math.asin((R1 @ v)[2])) == pytest.approx(math.degrees(demo._pitch_back), abs=0.3)
    p_plan, yaw = demo._last_cmd
    k = min(int(round(t_end / demo.dt)), len(demo._tremor) - 1)
    R_plan = quat_to_mat(hand_quat(yaw, *demo.style.tilt))
    np.testing.assert_allclose(data.mocap_pos[demo._mocap] + R1 @ demo._pivot,
                               p_plan + demo._tremor[k] + R_plan @ demo._pivot, atol=1e-9)


def test_params_entry_validates_and_its_trial_seeds_are_disjoint():
    from pipeline.tasks import task_spec
    from sim.tasks import world_for

    spec = task_spec("scoop")
    assert spec.rotation == "none" and spec.release == "hold"
    assert spec.grasp.centre == "top" and spec.grasp.min_height_m == 0.08
    world_for("scoop")  # prompts agree with the world's
    assert_trials_apart_from_demos(spec)


def test_the_robot_world_records_the_ball_for_the_judge():
    """A closed-loop trial's world logs the ball through the world's observe; a robot that
    never moves never picked the scoop up."""
    from sim.robot_env import RobotWorld, truth_success

    world = RobotWorld("scoop", 205000, SimConfig(distractors=(1, 1), width=64, height=64))
    try:
        for _ in range(3):
            world.advance(0.05)
        ball = world.log.extra["ball"]
        assert len(ball) == 3 and all(abs(h) < 0.002 and not inside for _, h, inside, _ in ball)
        r = truth_success(world, None, completed=True)
        assert r["outcome"] == "process_failure" and "never picked up" in r["reason"]
    finally:
        world.close()


def test_a_round_target_has_a_footprint_for_the_recorders_drop_check(scene):
    """The scoop's target is the ball (a sphere, no box extents): a scoop dropped in the air is
    judged against the ball's bounding box (sim/judge.py), as a box target's footprint."""
    from sim.judge import footprint_local, over_target

    ball = np.array(scene.objects[1].pos)
    poses = np.stack([yaw_pose(ball + [0.005, -0.008, 0.1]), yaw_pose(ball), yaw_pose(scene.objects[2].pos)])
    local, half = footprint_local(scene, poses, "red ball")
    np.testing.assert_allclose(half, [scoop.BALL_RADIUS] * 3)
    np.testing.assert_allclose(local, [0.005, -0.008, 0.1], atol=1e-12)
    assert over_target(scene, poses)
    poses[0] = yaw_pose(ball + [0.05, 0.0, 0.1])
    assert not over_target(scene, poses)
