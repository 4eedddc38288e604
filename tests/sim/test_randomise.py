"""`simulate.randomise`: per-episode rigs and looks (sim/randomise.py)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ParamsError
from sim.config import RandomiseConfig, SimConfig, load_sim_config

ALL = RandomiseConfig(rig=True, lights=True, textures=True)


def test_randomise_is_off_by_default_and_its_ranges_are_checked(tmp_path: Path):
    assert not SimConfig().randomise.any
    p = tmp_path / "params.yaml"
    p.write_text("simulate:\n  randomise: {rig: true, separation_deg: [30, 20]}\n")
    with pytest.raises(ParamsError, match="separation_deg"):
        load_sim_config(p)
    p.write_text("simulate:\n  randomise: {rig: true, elevation_deg: [30, 85]}\n")
    with pytest.raises(ParamsError, match="elevation_deg"):
        load_sim_config(p)
    p.write_text("simulate:\n  randomise: {rig: true, distance_m: [0.5, 0.7]}\n")
    assert load_sim_config(p).randomise == RandomiseConfig(rig=True, distance_m=(0.5, 0.7))


def test_randomised_rigs_span_the_ranges_perception_is_held_to():
    from sim.randomise import episode_cameras, rig_figures

    rng = np.random.default_rng(0)
    figs = [rig_figures(episode_cameras(["cam0", "cam1"], RandomiseConfig(rig=True), rng)) for _ in range(200)]
    base = np.array([f["baseline_m"] for f in figs])
    conv = np.array([f["convergence_deg"] for f in figs])
    assert 0.03 < base.min() < 0.15 and 0.45 < base.max() < 0.65, (base.min(), base.max())
    assert conv.min() < 12 and conv.max() > 30, (conv.min(), conv.max())


def test_looks_change_the_pixels_and_keep_the_scene():
    from sim.demos import _build
    from sim.randomise import randomised
    from sim.render import RigRenderer
    from sim.tasks import world_for

    def first_frame(cfg):
        cfg, look, _ = randomised(cfg, 7)
        scene, model, data, _ = _build("stack", 0, 7, cfg, "demonstrator", world_for("stack"), look)
        r = RigRenderer(model, cfg.camera_names, 64, 64, scene.body_labels(), fast=True)
        try:
            rgb, _, seg = r.render(data)
        finally:
            r.close()
        return scene, rgb, seg

    plain, rgb0, seg0 = first_frame(SimConfig())
    # every switch off: the very same MJCF as before randomisation existed
    off, _, _ = first_frame(SimConfig(randomise=RandomiseConfig(separation_deg=(20, 30))))
    assert off.xml == plain.xml
    looks, rgb1, seg1 = first_frame(SimConfig(randomise=RandomiseConfig(lights=True, textures=True)))
    assert looks.objects == plain.objects and looks.distractors == plain.distractors
    assert np.array_equal(seg1, seg0)  # the same scene from the same cameras ...
    table = seg0 == 0
    assert np.abs(rgb1.astype(int) - rgb0)[table].mean() > 10  # ... under other lights, on another table


def test_a_randomised_rig_is_recorded_as_the_episodes_own_calibration(tmp_path: Path):
    from pipeline.formats import FormatError, list_episodes, read_episode_rig, read_rig, write_episode_rig
    from pipeline.validate import validate
    from sim.config import RIG_PRESETS
    from sim.demos import generate_task
    from sim.randomise import rig_figures

    cfg = SimConfig(duration_s=0.5, randomise=ALL)
    generate_task("stack", 2, seed=3, out_root=tmp_path, cfg=cfg, workers=1)
    task_dir = tmp_path / "stack"
    nominal = read_rig(task_dir)  # the task's rig stays the nominal one: the robot's evaluation uses it
    parallel = RIG_PRESETS["parallel"]()
    assert np.allclose(nominal.cameras["cam1"].T_world_cam[:3, 3], parallel["cam1"].pos)
    eps = list_episodes(task_dir)
    rigs = [ep.rig() for ep in eps]
    assert all(ep.rig_path == ep.dir / "rig.json" for ep in eps)
    assert not np.allclose(rigs[0].cameras["cam0"].T_world_cam, rigs[1].cameras["cam0"].T_world_cam)
    for ep, rig in zip(eps, rigs):
        drawn = json.loads((ep.dir / "meta.json").read_text())["extra"]["randomised"]
        pos = [c.T_world_cam[:3, 3] for c in rig.cameras.values()]
        assert drawn["rig"]["baseline_m"] == pytest.approx(np.linalg.norm(pos[1] - pos[0]), abs=1e-6)
        assert set(drawn["look"]) >= {"table_rgb", "key_pos"}
        # what was rendered is what the calibration says: the cup's centre projects onto its pixels
        import zarr

        truth = zarr.open_group(str(ep.truth_path), mode="r")
        cup = np.asarray(truth["object_poses"][0, 0, :3, 3])
        for c, cam in enumerate(rig.cameras.values()):
            (u, v), z = cam.project(cup)
            assert z > 0 and truth["segmentation"][c, 0, int(round(v)), int(round(u))] == 1, (ep.episode_id, c)
    report = validate(task_dir)
    assert report.ok, report.problems
    # an episode's own rig must keep the task's camera names
    renamed = replace(rigs[0], cameras={"left" if k == "cam0" else k: v for k, v in rigs[0].cameras.items()})
    write_episode_rig(eps[0].dir, renamed)
    with pytest.raises(FormatError, match=r"000000/rig.json: cameras are \['left', 'cam1'\]"):
        read_episode_rig(eps[0].dir)
    assert not validate(task_dir).ok
    assert rig_figures(dict(parallel))["convergence_deg"] == pytest.approx(0.0, abs=1e-3)


def _without_clutter(xml: str) -> str:
    import re

    return re.sub(r'\n    <body name="distractor\d+".*?</body>', "", xml, flags=re.S)


def test_randomised_clutter_varies_count_kind_and_shade_and_keeps_the_rest_of_the_scene():
    import colorsys

    from sim.clutter import DISTRACTOR_COLOURS, MORE_KINDS
    from sim.demos import _build
    from sim.randomise import randomised
    from sim.tasks import world_for

    counts, kinds = [], set()
    clutter = SimConfig(randomise=RandomiseConfig(distractors=True, distractor_count=(0, 6)))
    for seed in range(40):
        plain, *_ = _build("stack", 0, seed, SimConfig(), "demonstrator", world_for("stack"))
        cfg, look, drawn = randomised(clutter, seed)
        varied, model, _, _ = _build("stack", 0, seed, cfg, "demonstrator", world_for("stack"), look)
        # the task objects, the hand and the room are drawn as without it: only the clutter differs
        assert varied.objects == plain.objects and _without_clutter(varied.xml) == _without_clutter(plain.xml)
        assert drawn["look"] == {"clutter_seed": look.clutter_seed}
        counts.append(len(varied.distractors))
        for d in varied.distractors:
            kinds.add(d["kind"])
            # a palette colour's hue in its own shade: no distractor takes a task object's colour word
            hue = colorsys.rgb_to_hsv(*d["rgb"])[0]
            assert hue == pytest.approx(colorsys.rgb_to_hsv(*DISTRACTOR_COLOURS[d["colour"]])[0], abs=1e-6)
            assert model.geom(d["name"]).rgba[:3] == pytest.approx(d["rgb"], abs=1e-6)
    assert min(counts) <= 1 and max(counts) >= 5, counts  # the usual clutter has 2 or 3
    assert kinds & set(MORE_KINDS) and len(kinds) >= 6, kinds
    with pytest.raises(ValueError, match="distractor_count"):
        RandomiseConfig(distractors=True, distractor_count=(4, 2))
