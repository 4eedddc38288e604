"""Simulator parts without full episodes: params, scenes, rendering, sensor model, CLI, bench."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.config import ParamsError, load_section
from pipeline.formats import TactilePad
from sim.config import CameraPose, SensorDepthConfig, SimConfig, load_sim_config
from sim.scenes import DISTRACTOR_COLOURS, build_scene, scene_xml
from sim.tasks import known_worlds, load_world

TASKS = ("stack", "weight_sort")
from sim.sensor_depth import degrade_depth, occlusion_mask


# ----------------------------------------------------------------------------- params


def test_empty_section_gives_defaults(tmp_path: Path):
    p = tmp_path / "params.yaml"
    p.write_text("simulate: {}\n")
    cfg = load_section("simulate", p)
    assert cfg == SimConfig()
    assert (cfg.fps, cfg.width, cfg.height, cfg.fast_render) == (20, 224, 224, True)
    assert (cfg.video.crf, cfg.video.pix_fmt) == (16, "yuv444p")
    assert cfg.substeps * cfg.timestep * cfg.fps == pytest.approx(1.0)
    # no duration given: each world's own
    assert [cfg.duration_for(t, load_world(t).duration_s) for t in TASKS] == [4.5, 5.0]


def test_default_cameras_form_a_parallel_20cm_stereo_pair():
    cams = SimConfig().cameras
    a, b = cams["cam0"], cams["cam1"]
    base = np.subtract(b.pos, a.pos)
    assert np.linalg.norm(base) == pytest.approx(0.20)
    da, db = np.subtract(a.lookat, a.pos), np.subtract(b.lookat, b.pos)
    assert np.allclose(da / np.linalg.norm(da), db / np.linalg.norm(db))  # parallel optical axes
    assert abs(np.dot(base, da)) < 1e-9  # baseline perpendicular to the axes


def test_rig_presets_name_their_cameras_and_refuse_a_clash(tmp_path: Path):
    from sim.config import RIG_PRESETS

    assert SimConfig().cameras == SimConfig(rig="parallel").cameras == RIG_PRESETS["parallel"]()
    conv = SimConfig(rig="converging").cameras
    da, db = (np.subtract(c.lookat, c.pos) for c in (conv["cam0"], conv["cam1"]))
    angle = np.degrees(np.arccos(np.dot(da, db) / np.linalg.norm(da) / np.linalg.norm(db)))
    assert 15.0 <= angle <= 60.0  # the converging range perception is held to (docs/sim.md)
    assert 0.10 <= np.linalg.norm(np.subtract(conv["cam1"].pos, conv["cam0"].pos)) <= 0.50
    # replace() passes the resolved cameras back in with the preset's name: that must agree
    assert dataclasses.replace(SimConfig(rig="converging"), fps=10).cameras == conv
    with pytest.raises(ValueError, match="rig: expected one of parallel, converging"):
        SimConfig(rig="wide")
    with pytest.raises(ValueError, match="rig: 'converging' is a preset, and cameras: gives other cameras"):
        SimConfig(rig="converging", cameras=SimConfig().cameras)
    p = tmp_path / "params.yaml"
    p.write_text("simulate:\n  rig: converging\n")
    assert load_sim_config(p).cameras == conv


def test_params_values_and_errors(tmp_path: Path):
    p = tmp_path / "params.yaml"
    p.write_text(
        "simulate:\n"
        "  fps: 10\n"
        "  duration_s: 3\n"
        "  cameras:\n"
        "    top: {pos: [0, -0.3, 0.8], lookat: [0, 0, 0], fovy_deg: 60}\n"
        "  sensor_depth: {enabled: false}\n"
        "  demonstrator: {speed_scale: [1.0, 1.1], tremor_mm: [0.5, 0.5]}\n")
    cfg = load_sim_config(p)
    assert cfg.fps == 10 and cfg.duration_for("stack", 4.5) == 3.0 and cfg.n_frames("stack", 4.5) == 30
    assert list(cfg.cameras) == ["top"] and cfg.cameras["top"] == CameraPose((0, -0.3, 0.8), (0, 0, 0), 60.0)
    assert cfg.sensor_depth.enabled is False and cfg.demonstrator.speed_scale == (1.0, 1.1)
    p.write_text("simulate:\n  sensor_depht: {}\n")
    with pytest.raises(ParamsError, match="sensor_depht"):
        load_sim_config(p)
    p.write_text("simulate:\n  demonstrator: {speed_scale: [2, 1]}\n")
    with pytest.raises(ParamsError, match="speed_scale"):
        load_sim_config(p)
    assert load_sim_config(tmp_path / "missing.yaml") == SimConfig()


# ----------------------------------------------------------------------------- scenes


@pytest.mark.parametrize("task", TASKS)
def test_scene_compiles_and_objects_rest_where_declared(task: str):
    rng = np.random.default_rng(5)
    scene = build_scene(task, rng, SimConfig())
    model = mujoco.MjModel.from_xml_string(scene.xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert [o.label for o in scene.objects] == list(range(1, len(scene.objects) + 1))
    assert scene.prompts.manipulated == scene.objects[0].name == "red cup"
    assert list(scene.prompts.context) == [o.name for o in scene.objects[1:]]
    assert 2 <= len(scene.distractors) <= 3
    assert {d["colour"] for d in scene.distractors} <= set(DISTRACTOR_COLOURS)
    for _ in range(250):  # 0.5 s: nothing falls or drifts
        mujoco.mj_step(model, data)
    for o in scene.objects:
        b = model.body(o.body).id
        assert np.allclose(data.xpos[b], o.pos, atol=2e-3), (o.name, data.xpos[b], o.pos)
        # the truth shape is the body's collision geom, centred on the body frame
        g = model.body_geomadr[b]
        assert np.allclose(model.geom_pos[g], 0) and model.geom_bodyid[g] == b
        if o.shape["type"] == "cylinder":
            assert model.geom_size[g][:2] == pytest.approx([o.shape["radius"], o.shape["half_height"]])
        else:
            assert model.geom_size[g] == pytest.approx(o.shape["half_extents"])
    cup = model.body("cup").id
    assert model.body_mass[cup] == pytest.approx(scene.objects[0].mass_kg)


def test_weight_classes_look_identical_but_weigh_differently():
    a = build_scene("weight_sort", np.random.default_rng(3), SimConfig(), variant="empty")
    b = build_scene("weight_sort", np.random.default_rng(3), SimConfig(), variant="weighted")
    ma, mb = (mujoco.MjModel.from_xml_string(s.xml) for s in (a, b))
    ca, cb = ma.body("cup").id, mb.body("cup").id
    assert ma.body_mass[ca] == pytest.approx(0.05) and mb.body_mass[cb] == pytest.approx(0.30)
    assert mb.body_inertia[cb][0] > ma.body_inertia[ca][0]
    ga, gb = ma.body_geomadr[ca], mb.body_geomadr[cb]
    assert np.array_equal(ma.geom_size[ga], mb.geom_size[gb])
    assert np.array_equal(ma.mat_rgba[ma.geom_matid[ga]], mb.mat_rgba[mb.geom_matid[gb]])
    assert a.place_on == "white tray" and b.place_on == "black tray"
    assert a.extra == {"weight_class": "empty", "cup_mass_kg": 0.05}


def test_weight_sort_white_side_fixes_or_draws_the_trays():
    def trays(side, seed):
        scene = build_scene("weight_sort", np.random.default_rng(seed), SimConfig(weight_sort_white_side=side))
        return {o.name: o.pos for o in scene.objects}

    for seed in range(6):
        left, right = trays("left", seed), trays("right", seed)
        assert left["white tray"][0] < 0 < left["black tray"][0]
        assert right["white tray"][0] > 0 > right["black tray"][0]
    assert {trays("random", s)["white tray"][0] < 0 for s in range(8)} == {True, False}
    with pytest.raises(ValueError, match="weight_sort_white_side"):
        SimConfig(weight_sort_white_side="middle")


def test_gripper_is_swappable_and_robot_is_built():
    xml = scene_xml("stack", np.random.default_rng(0), SimConfig(), gripper="demonstrator")
    assert "demo_hand" in xml and "demo_pad_left" in xml
    robot = build_scene("stack", np.random.default_rng(0), SimConfig(), gripper="robot")  # sim/robot_gripper.py
    assert robot.gripper.kind == "robot" and "robot_pad_left" in robot.xml and "demo_hand" not in robot.xml
    with pytest.raises(ValueError, match="unknown gripper"):
        build_scene("stack", np.random.default_rng(0), SimConfig(), gripper="claw")
    with pytest.raises(ValueError, match="unknown task world 'juggle'.*worlds in sim/tasks: .*stack.*weight_sort"):
        build_scene("juggle", np.random.default_rng(0), SimConfig())
    assert set(TASKS) <= set(known_worlds())


def test_demonstrator_pads_grip_settings():
    scene = build_scene("stack", np.random.default_rng(0), SimConfig())
    model = mujoco.MjModel.from_xml_string(scene.xml)
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and 5 <= model.opt.impratio <= 10
    for g in scene.gripper.pad_geoms:
        gid = model.geom(g).id
        assert model.geom_condim[gid] == 4 and model.geom_friction[gid][0] >= 1.0
    assert model.body_gravcomp[model.body(scene.gripper.root_body).id] == 1


# ----------------------------------------------------------------------------- rendering


def test_render_labels_depth_and_rig_projection():
    from sim.render import RigRenderer, rig_cameras

    cfg = SimConfig(width=96, height=80, cameras=SimConfig().cameras)
    scene = build_scene("weight_sort", np.random.default_rng(2), cfg)
    model = mujoco.MjModel.from_xml_string(scene.xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with RigRenderer(model, cfg.camera_names, cfg.width, cfg.height, scene.body_labels()) as r:
        colour_only = r.render(data, truth=False)
        rgb, depth, labels = r.render(data)
        # the colour pass alone (a closed-loop step with stereo depth) sees the same pixels
        assert colour_only[1:] == (None, None) and np.array_equal(colour_only[0], rgb)
        assert np.array_equal(r.render(data, truth=False)[0], rgb)  # and again after a truth pass
    assert rgb.shape == (2, 80, 96, 3) and depth.shape == labels.shape == (2, 80, 96)
    assert set(np.unique(labels)) == {0, 1, 2, 3}
    cams = rig_cameras(model, data, cfg.camera_names, cfg.width, cfg.height)
    for c, cam in enumerate(cams.values()):
        assert cam.fx == pytest.approx((80 / 2) / math.tan(math.radians(55) / 2))
        for o in scene.objects:  # every object centre projects onto its own label
            uv, z = cam.project(data.xpos[model.body(o.body).id])
            u, v = np.round(uv).astype(int)
            assert labels[c, v, u] == o.label
        # the red cup is red in RGB where it is labelled 1
        cup = labels[c] == 1
        assert rgb[c][cup][:, 0].mean() > 2 * rgb[c][cup][:, 1].mean()
    # quality mode (MSAA + shadows) changes the colour pass only: depth and labels are exact
    model_q = mujoco.MjModel.from_xml_string(scene.xml)
    with RigRenderer(model_q, cfg.camera_names, cfg.width, cfg.height, scene.body_labels(), fast=False) as r:
        rgb_q, depth_q, labels_q = r.render(data)
    assert np.array_equal(labels_q, labels) and np.array_equal(depth_q, depth)
    assert not np.array_equal(rgb_q, rgb)


# ----------------------------------------------------------------------------- sensor depth


def test_occlusion_band_left_of_a_foreground_object():
    z = np.full((40, 120), 0.8)
    z[10:30, 60:80] = 0.6
    occ = occlusion_mask(z, fx=215.0, baseline_m=0.095)
    band = 215 * 0.095 * (1 / 0.6 - 1 / 0.8)  # disparity jump, px
    cols = np.nonzero(occ[20])[0]
    assert len(cols) == pytest.approx(band, abs=1.5)
    assert cols.max() < 60 and cols.min() >= 60 - math.ceil(band) - 1  # just left of the object
    assert not occ[:10].any() and not occ[:, 80:].any()


def test_sensor_noise_grows_with_z_squared_and_is_quantised():
    cfg = SensorDepthConfig(dropout_prob=0.0, noise_correlated_fraction=0.0)
    rgb = np.full((100, 100, 3), 128, np.uint8)
    stds = {}
    for z in (0.5, 1.0, 2.0):
        out = degrade_depth(np.full((100, 100), z, np.float32), rgb, 215.0, np.random.default_rng(0), cfg)
        assert out.dtype == np.uint16 and (out > 0).all()
        stds[z] = (out.astype(float) - z * 1000).std()
    assert stds[1.0] == pytest.approx(cfg.noise_std_mm_at_1m, rel=0.15)
    assert stds[2.0] / stds[1.0] == pytest.approx(4.0, rel=0.2)
    flat = degrade_depth(np.full((50, 50), 0.7, np.float32), rgb[:50, :50], 215.0, np.random.default_rng(1),
                         SensorDepthConfig(noise_std_mm_at_1m=0.0, dropout_prob=0.0, depth_unit_mm=5.0))
    assert set(np.unique(flat)) == {700}


def test_sensor_holes_on_dark_surfaces_and_out_of_range():
    z = np.full((80, 80), 0.7, np.float32)
    z[:, 70:] = 8.0  # beyond max range
    rgb = np.full((80, 80, 3), 150, np.uint8)
    rgb[:40, :40] = 5  # black patch
    out = degrade_depth(z, rgb, 215.0, np.random.default_rng(0), SensorDepthConfig())
    assert (out[:, 71:] == 0).all()  # (column 70 is an edge: flying pixels may land there)
    dark_holes = (out[:40, :40] == 0).mean()
    bright_holes = (out[40:, :40] == 0).mean()
    assert dark_holes > 0.4 and bright_holes < 0.02
    same = degrade_depth(z, rgb, 215.0, np.random.default_rng(0), SensorDepthConfig())
    assert np.array_equal(out, same)  # seeded


# ----------------------------------------------------------------------------- CLI and bench


def test_cli_demos_writes_task_folder(tmp_path: Path):
    from ocra.commands.sim import app
    from pipeline.validate import validate

    params = tmp_path / "params.yaml"
    params.write_text("simulate:\n  duration_s: 1.5\n  width: 64\n  height: 64\n")
    out = tmp_path / "raw"
    r = CliRunner().invoke(app, ["demos", "--task", "stack", "--episodes", "1", "--seed", "3",
                                 "--out", str(out), "--workers", "1", "--params", str(params)])
    assert r.exit_code == 0, r.output
    assert "1 demonstrations" in r.output or "1/1" in r.output
    assert validate(out / "stack").ok
    meta = json.loads((out / "stack" / "episodes" / "000000" / "meta.json").read_text())
    assert meta["n_frames"] == 30 and meta["seed"] == 3
    bad = CliRunner().invoke(app, ["demos", "--task", "juggle", "--out", str(out)])
    assert bad.exit_code != 0


def test_bench_reports_throughput():
    from ocra.bench.sim import bench_sim

    r = bench_sim(frames=6, cfg=SimConfig(width=64, height=64))
    assert {"frames_per_s", "render_ms_per_frame_pair", "physics_steps_per_s"} <= set(r)
    assert r["frames_per_s"] > 0 and r["physics_steps_per_s"] > 0


# ----------------------------------------------------------------------------- hooks


class _RecordingHook:
    """A stand-in for the tactile sensor: sees every frame, writes one file, adds meta."""

    tactile_pads = {"left": TactilePad(32, 24, 0.1), "right": TactilePad(32, 24, 0.1)}

    def on_start(self, ctx):
        self.n, self.touching, self.shapes = 0, 0, ctx.objects

    def on_frame(self, ctx, rec):
        assert rec.index == self.n and rec.pad_poses.shape == (2, 4, 4) and rec.pad_forces.shape == (2, 3)
        for pad in (0, 1):
            if rec.pad_contact[pad] >= 0:
                assert rec.contact_object_pose(pad).shape == (4, 4)
                self.touching += 1
        self.n += 1

    def on_finish(self, ctx, episode_dir):
        (episode_dir / "hook.json").write_text(json.dumps({"frames": self.n}))
        return {"hook_frames": self.n, "hook_touching": self.touching}


def test_frame_hooks_see_every_frame_and_write_outputs(tmp_path: Path):
    from pipeline.formats import read_meta, read_rig
    from sim.config import CameraPose
    from sim.demos import generate_task

    cfg = SimConfig(duration_s=2.0, width=48, height=48,
                    cameras={"cam0": CameraPose((-0.1, -0.52, 0.45), (-0.1, 0.03, 0.0))},
                    sensor_depth=SensorDepthConfig(enabled=False))
    generate_task("stack", 1, seed=4, out_root=tmp_path, cfg=cfg, workers=1, hooks=[_RecordingHook])
    ep = tmp_path / "stack" / "episodes" / "000000"
    meta = read_meta(ep)
    assert meta.extra["hook_frames"] == meta.n_frames == 40
    assert meta.extra["hook_touching"] > 10  # the pads touched the cup while it was carried
    assert json.loads((ep / "hook.json").read_text()) == {"frames": 40}
    assert not (ep / "depth.zarr").exists()
    assert set(read_rig(tmp_path / "stack").tactile_pads) == {"left", "right"}
