"""The Pour world (sim/tasks/pour.py, sim/pour_tilt.py): its scene's ranges and water, what
counts as water in the pot and in the cup, its truth judge on hand-made trials (a success and
each failure), real demonstrations judged by it, the tilt about the spout's tip, the world's
simulator-state hooks, and its params.yaml entry."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from sim.config import SimConfig
from sim.judge import Trial, TrialLog
from sim.scenes import build_scene
from sim.tasks import load_world, pour
from tests.sim.conftest import assert_trials_apart_from_demos, yaw_pose

CFG = SimConfig(distractors=(2, 2))


@pytest.fixture(scope="module")
def scene():
    return build_scene("pour", np.random.default_rng(7), CFG)



def _trial(scene, water=None, carried=True, completed=True, stop=None, collision_n=0.0, tilt=95.0,
           fell=0.0) -> Trial:
    """A finished pour; ``water``: the (t, in pot, in cup) series (default: all of it in the pot,
    then 40 of 48 in the cup and 2 still in the pot)."""
    if water is None:
        water = [(0.1 * i, pour.N_WATER, 0) for i in range(10)] + [(1.0, 2, 40)]
    final = np.stack([yaw_pose(scene.manipulated.pos, scene.manipulated.yaw), yaw_pose(scene.objects[1].pos)])
    log = TrialLog(cup_start=final[0], context_start=final[1:], carried=carried, collision_n=collision_n,
                   max_lift_m=0.1, max_tilt_deg=tilt, dropped_above_m=fell, samples=len(water),
                   extra={"water": water})
    return Trial(scene, final, log, stop, completed, released=False, still_held=True)


def test_world_entries_and_scene(scene):
    w = load_world("pour")
    assert w.prompts.manipulated == "brown teapot" and w.prompts.context == ("red cup",)
    assert [o.name for o in scene.objects] == ["brown teapot", "red cup"] and scene.place_on == "red cup"
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SPECULATIVE)
    # the pot is one free body of its parts' masses, standing on its base
    assert model.body_mass[model.body("teapot").id] == pytest.approx(pour.POT_MASS)
    assert scene.manipulated.pos[2] == pytest.approx(-pour.BODY_BOTTOM)
    # the water: N_WATER frictionless spheres with three slide joints, none a scene object
    water = [model.body(f"water{i}").id for i in range(pour.N_WATER)]
    assert all(model.body_jntnum[b] == 3 for b in water)
    assert all(model.geom_condim[model.body_geomadr[b]] == 1 for b in water)
    assert "water0" not in scene.body_labels()
    # the handle's top stands over everything else of the pot (the grasp's top band finds it)
    tops = [pos[2] + half[2] * math.cos(pitch) + half[1] * abs(math.sin(pitch)) for _, half, pos, pitch in pour.PARTS]
    assert pour.HANDLE_HALF - max(tops) > 0.012


def test_scenes_put_the_cup_ahead_of_the_spout_in_view():
    from sim.clutter import in_view

    sides = set()
    for seed in range(30):
        layout = pour.scene(np.random.default_rng(seed), CFG)
        pot, cup = layout.objects
        heading = pot.yaw + math.pi / 2  # across the cameras' view, either way
        assert min(abs(math.remainder(heading, math.pi)), 1.0) <= pour.SPOUT_YAW_RAD + 1e-9
        assert layout.extra["spout_heading_rad"] == pytest.approx(heading)
        sides.add(math.cos(heading) > 0)
        body = np.array(pot.pos[:2]) + [-pour.BODY_Y * math.sin(pot.yaw), pour.BODY_Y * math.cos(pot.yaw)]
        off = np.array(cup.pos[:2]) - body
        assert pour.CUP_FROM_POT_M[0] - 1e-9 <= np.linalg.norm(off) <= pour.CUP_FROM_POT_M[1] + 1e-9
        bearing = math.remainder(math.atan2(off[1], off[0]) - heading, 2 * math.pi)
        assert abs(bearing) <= pour.CUP_BEARING_RAD + 1e-9
        assert in_view(CFG, (*cup.pos[:2], 0.0), margin=0.06) and in_view(CFG, (*pot.pos[:2], 0.0), margin=0.06)
        # every sphere starts over the pot's inside, apart from the others
        T = yaw_pose(pot.pos, pot.yaw)
        water = pour.water_start(np.random.default_rng(seed), pot)
        local = (water - T[:3, 3]) @ T[:3, :3]
        assert np.all(local[:, :2] >= pour.INSIDE_LO[:2]) and np.all(local[:, :2] <= pour.INSIDE_HI[:2])
        gaps = np.linalg.norm(water[:, None] - water[None], axis=2) + np.eye(len(water))
        assert gaps.min() >= 2 * pour.WATER_RADIUS
    assert sides == {True, False}  # both ways across


def test_water_state_counts_the_pot_and_the_cup(scene):
    T_pot = yaw_pose((0.0, -0.1, 0.1), 0.3)
    cup = np.array([0.1, 0.1, pour.CUP_BASE_HALF])
    poses = np.stack([T_pot, yaw_pose(cup)])
    in_pot = T_pot[:3, :3] @ [0.0, pour.BODY_Y, pour.BODY_BOTTOM + 0.01] + T_pot[:3, 3]
    in_cup = cup + [0.02, -0.01, 0.02]
    over_cup = cup + [0.0, 0.0, 0.2]  # falling into it: not yet in
    outside = cup + [pour.CUP_INNER + 0.004, 0.0, 0.01]
    on_table = np.array([0.3, 0.0, pour.WATER_RADIUS])
    water = np.stack([in_pot, in_cup, in_cup + [0, 0, 0.012], over_cup, outside, on_table])
    assert pour.water_state(scene, poses, water) == (1, 2)


@pytest.mark.parametrize("in_pot, in_cup, ok", [(2, 40, True), (38, 10, True), (0, 24, True), (0, 23, False),
                                                (40, 8, False), (48, 0, False)])
def test_poured_needs_half_the_poured_and_a_fifth_of_all(in_pot, in_cup, ok):
    assert pour.poured(in_pot, in_cup)["success"] is ok


def test_judge_success_and_the_pour_missed(scene):
    r = pour.judge(_trial(scene))
    assert r["outcome"] == "success" and r["pour"]["in_cup"] == 40, r["reason"]
    from stages.evaluate import JUDGE_FIGURES  # what a trial keeps of them in trials.json

    assert {k for k in JUDGE_FIGURES if k in r} == {"pour"}
    missed = pour.judge(_trial(scene, water=[(0.0, 48, 0), (1.0, 0, 10)]))
    assert missed["outcome"] == "outcome_failure" and "missed the cup: 10 of the 48" in missed["reason"]


@pytest.mark.parametrize("kw, why", [({"stop": "workspace"}, "safety stop"), ({"collision_n": 60.0}, "collision"),
                                     ({"carried": False}, "never picked up"), ({"fell": 0.1}, "drop"),
                                     ({"tilt": 30.0}, "tilt never came"), ({"completed": False}, "never completed")])
def test_judge_process_failures(scene, kw, why):
    r = pour.judge(_trial(scene, **kw))
    assert r["outcome"] == "process_failure" and why in r["reason"], r["reason"]


def test_outcome_needs_the_simulator_state(scene):
    with pytest.raises(ValueError, match="needs the simulator state"):
        pour.outcome(scene, np.stack([np.eye(4), np.eye(4)]))


@pytest.mark.parametrize("index", [1, 4])
def test_a_demonstration_pours_into_the_cup_under_the_truth_judge(index):
    """Real demonstrations (physics only, as the simulate stage runs them) pour most of the
    water into the cup."""
    from sim.demo_judge import judge_demonstration

    r = judge_demonstration("pour", index, 6000 + index, keep_log=True)
    assert r["outcome"] == "success", r["reason"]
    assert r["pour"]["in_cup"] >= 40 and r["max_tilt_deg"] >= 80.0 and r["collision_n"] < 40.0
    # keep_log: the world's own series, a count per frame, ending where the judge read it
    water = r["log_extra"]["water"]
    assert len(water) == SimConfig().n_frames("pour", pour.DURATION_S)
    assert water[0][1:] == (pour.N_WATER, 0) and water[-1][1:] == (r["pour"]["in_pot"], r["pour"]["in_cup"])


def _run_to(demo, model, data, t_end: float, t: float = 0.0) -> float:
    while t < t_end:
        demo.apply(t, data)
        mujoco.mj_step(model, data)
        t += CFG.timestep
    return t


def test_the_tilt_turns_about_the_spouts_tip_towards_the_spout():
    """Through the pour the hand turns about the horizontal axis across the spout by the drawn
    angle (the pot's top towards the spout), the tip staying where the plan puts it less the dip;
    the spout faces the cup."""
    from sim.contacts import PadForceReader
    from sim.demonstrator import hand_quat, quat_to_mat
    from sim.demos import SETTLE_S, _build

    w = load_world("pour")
    sc, model, data, rngs = _build("pour", 0, 6000, CFG, "demonstrator", w)
    pads = PadForceReader(model, sc.gripper.pad_geoms, sc.gripper.pad_sites, {})
    demo = w.demonstrator(sc, model, rngs["demo"], CFG.demonstrator, w.duration_s, pads)
    demo.reset(data)
    for _ in range(int(round(SETTLE_S / CFG.timestep))):
        demo.apply(0.0, data)
        mujoco.mj_step(model, data)
    t = _run_to(demo, model, data, demo.t_start["tilt"])
    demo.apply(demo.t_start["tilt"], data)
    R0 = quat_to_mat(data.mocap_quat[demo._mocap])
    to_cup = np.array(sc.objects[1].pos[:2]) - data.xpos[demo._cup_body][:2]  # from the pot, upright
    t_pour_end = demo.t_start["untilt"] - 1e-6
    _run_to(demo, model, data, t_pour_end, t)
    demo.apply(t_pour_end, data)
    R1 = quat_to_mat(data.mocap_quat[demo._mocap])
    angle = math.degrees(math.acos(np.clip((np.trace(R1 @ R0.T) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(math.degrees(demo._tilt + demo._extra), abs=0.5)
    R_pot = data.xmat[demo._cup_body].reshape(3, 3)
    heading = R_pot[:2, 1] / np.linalg.norm(R_pot[:2, 1])
    assert R_pot[:, 2] @ [*heading, 0.0] > 0.9  # the top faces the spout's side, near level
    assert heading @ (to_cup / np.linalg.norm(to_cup)) > 0.95
    p_plan, yaw = demo._last_cmd
    k = min(int(round(t_pour_end / demo.dt)), len(demo._tremor) - 1)
    R_plan = quat_to_mat(hand_quat(yaw, *demo.style.tilt))
    np.testing.assert_allclose(data.mocap_pos[demo._mocap] + R1 @ demo._pivot,
                               p_plan + demo._tremor[k] + R_plan @ demo._pivot - [0, 0, demo._dip], atol=1e-9)


def test_worlds_without_a_state_parameter_are_called_as_before():
    """``observe``/``outcome`` get (model, data) only when they ask for it (sim/tasks/__init__.py)."""
    from sim.tasks import _takes_state, scoop

    assert _takes_state(pour.observe) and _takes_state(pour.outcome)
    assert not _takes_state(scoop.observe) and not _takes_state(scoop.outcome)


def test_params_entry_validates_and_its_trial_seeds_are_disjoint():
    from pipeline.tasks import task_spec
    from sim.tasks import world_for

    spec = task_spec("pour")
    assert spec.rotation == "registered" and spec.release == "hold" and spec.grasp.centre == "top"
    world_for("pour")  # prompts agree with the world's
    assert_trials_apart_from_demos(spec)


def test_the_robot_world_records_the_water_for_the_judge():
    """A closed-loop trial's world logs the water through the world's observe (with the
    simulator state); a robot that never moves never picked the pot up."""
    from sim.robot_env import RobotWorld, truth_success

    world = RobotWorld("pour", 206000, SimConfig(distractors=(1, 1), width=64, height=64))
    try:
        for _ in range(3):
            world.advance(0.05)
        water = world.log.extra["water"]
        assert len(water) == 3 and all(p == pour.N_WATER and c == 0 for _, p, c in water)
        r = truth_success(world, None, completed=True)
        assert r["outcome"] == "process_failure" and "never picked up" in r["reason"]
    finally:
        world.close()
