"""The Texture Sort world (sim/tasks/texture_sort.py): two look-alike prisms, the demonstrations'
two situations, the grasp on two flats, and the two-pick judge."""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from sim import demo_judge
from sim.config import SimConfig
from sim.judge import Trial, TrialLog
from sim.render import RigRenderer
from sim.scenes import build_scene
from sim.tasks import load_world, texture_sort

CFG = SimConfig(distractors=(2, 2))


def _scene(variant: str, seed: int = 3):
    return build_scene("texture_sort", np.random.default_rng(seed), CFG, "robot", variant)


def test_the_prisms_differ_only_in_their_cross_section():
    s = _scene("hex/first")
    front, back = s.object("front red prism"), s.object("back red prism")
    assert (front.shape["sides"], back.shape["sides"]) == (6, 8)
    for key in ("across_flats", "half_height"):
        assert front.shape[key] == back.shape[key]
    assert front.mass_kg == back.mass_kg and front.label == 1 and back.role == "context"
    assert s.place_on == "white tray" and s.extra["targets"] == {"front red prism": "white tray",
                                                                  "back red prism": "black tray"}
    # one material for both: the same colour in every camera
    model = mujoco.MjModel.from_xml_string(s.xml)
    mats = {model.geom_matid[model.geom(o.body).id] for o in (front, back)}
    assert len(mats) == 1
    # the mesh is the shape the tactile model is told: its corners at the circumradius
    g = model.geom(front.body)
    verts = model.mesh_vert[model.mesh_vertadr[g.dataid[0]]:][:model.mesh_vertnum[g.dataid[0]]]
    assert np.max(np.hypot(verts[:, 0], verts[:, 1])) == pytest.approx(front.half_width, abs=2e-4)


def test_the_second_situation_has_the_first_prism_on_its_side():
    s = _scene("oct/second")
    front, back = s.object("front red prism"), s.object("back red prism")
    assert front.shape["sides"] == 8 and back.shape["sides"] == 6
    tray = s.object("white tray")  # the hexagon's side
    assert back.pos[2] == pytest.approx(2 * tray.shape["half_extents"][2] + back.top_z_offset)
    local = np.array(back.pos[:2]) - np.array(tray.pos[:2])
    assert np.all(np.abs(local) < np.array(tray.shape["half_extents"][:2]))
    # nearest the cameras: the one the place word "front" names
    assert front.pos[1] < back.pos[1]


def test_trials_start_at_the_first_pick_and_demonstrations_show_both():
    w = load_world("texture_sort")
    assert w.picks == 2 and w.movable_context == ("back red prism",)
    assert {w.trial_variant(n) for n in range(200_000, 200_020)} == {"hex/first", "oct/first"}
    assert {w.episode_variant(n) for n in range(8)} == set(texture_sort.VARIANTS)
    assert load_world("stack").trial_variant(5) is None


def test_the_place_word_picks_each_prism_in_both_views():
    """Classical masks on a rendered first frame: each prompt takes its own prism."""
    from pipeline.config import load_section
    from pipeline.masks.base import place_word
    from pipeline.masks.classical import ObjectTracker, colour_candidates, colour_words, hsv_video

    p = load_section("masks").classical
    for variant in ("hex/first", "oct/second"):
        s = _scene(variant, seed=11)
        names = [o.name for o in s.objects]
        model = mujoco.MjModel.from_xml_string(s.xml)
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        r = RigRenderer(model, CFG.camera_names, CFG.width, CFG.height, s.body_labels(), fast=True)
        rgb, _, seg = r.render(data)
        r.close()
        words = [colour_words(n, p.colours) for n in names]
        for c in range(len(rgb)):
            cands = colour_candidates(hsv_video(rgb[c][None], p.blur_px), words, p)
            for k, o in enumerate(s.objects):
                mask = ObjectTracker(p, place_word(o.name)).acquire(cands[k][0])
                truth = seg[c] == o.label
                assert (mask & truth).sum() / (mask | truth).sum() > 0.8, (variant, c, o.name)


def test_the_demonstrator_closes_on_two_flats_and_sorts():
    for index in (0, 3):  # hex/first, oct/second
        v = demo_judge.judge_demonstration("texture_sort", index, 4000 + index, CFG)
        assert v["outcome"] == "success", v
    s = build_scene("texture_sort", np.random.default_rng(5), CFG, "demonstrator", "hex/first")
    model = mujoco.MjModel.from_xml_string(s.xml)
    from sim.contacts import PadForceReader

    pads = PadForceReader(model, s.gripper.pad_geoms, s.gripper.pad_sites, {})
    for seed in range(6):
        demo = texture_sort.demonstrator(s, model, np.random.default_rng(seed), CFG.demonstrator, 5.0, pads)
        rel = (demo.style.yaw_grasp - s.manipulated.yaw) % (math.pi / 3)
        assert min(rel, math.pi / 3 - rel) < math.radians(8)  # the hand turned to a face pair
    # the carry clears the other prism, not only the tray
    assert demo._carry_over_top() == pytest.approx(2 * texture_sort.HALF_HEIGHT + texture_sort.CARRY_ABOVE_M)


def _trial(scene, front_on: str, back_on: str, released: bool = True, back_lift: float = 0.08) -> Trial:
    names = [o.name for o in scene.objects]
    start = np.stack([np.eye(4) for _ in names])
    for k, o in enumerate(scene.objects):
        start[k][:3, 3] = o.pos
    final = start.copy()
    for prism, tray_name in (("front red prism", front_on), ("back red prism", back_on)):
        tray = scene.object(tray_name)
        final[names.index(prism)][:3, :3] = np.eye(3)
        final[names.index(prism)][:3, 3] = [tray.pos[0], tray.pos[1],
                                           2 * tray.shape["half_extents"][2] + texture_sort.HALF_HEIGHT]
    log = TrialLog(cup_start=start[0], context_start=start[1:], carried=True, max_lift_m=0.08, samples=80,
                   extra={"back_max_lift_m": back_lift})
    return Trial(scene, final, log, None, completed=released, released=released, still_held=False,
                 movable_context=("back red prism",), picks=2)


def test_the_judge_wants_both_prisms_on_their_sides():
    s = _scene("hex/first")
    ok = texture_sort.judge(_trial(s, "white tray", "black tray"))
    assert ok["outcome"] == "success", ok["reason"]
    assert ok["prisms"]["back red prism"]["shape"] == "oct" and ok["prisms"]["back red prism"]["success"]
    swapped = texture_sort.judge(_trial(s, "white tray", "white tray"))
    assert swapped["outcome"] == "outcome_failure"
    assert swapped["reason"] == "the oct prism (back red prism) ended on the white tray, not the black tray"
    stalled = texture_sort.judge(_trial(s, "white tray", "black tray", released=False))
    assert stalled["outcome"] == "process_failure" and stalled["reason"].startswith("stall")
    # one pick (a demonstration): the pick-and-place judge of the front prism alone
    one = texture_sort.judge(replace(_trial(s, "white tray", "white tray"), picks=1))
    assert one["outcome"] == "success"


def test_a_spec_must_say_the_worlds_picks():
    from pipeline.tasks import TaskSpec
    from sim.tasks import check_spec

    w = load_world("texture_sort")
    check_spec("texture_sort", TaskSpec(picks=2), w)
    with pytest.raises(ValueError, match="tasks.texture_sort.picks is 1, but a trial of world 'texture_sort' is 2"):
        check_spec("texture_sort", TaskSpec(), w)
    with pytest.raises(ValueError, match="picks must be a whole number >= 1"):
        TaskSpec(picks=0)
