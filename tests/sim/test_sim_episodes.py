"""Simulated episodes: format, determinism, geometric truth, task outcomes, forces, sensor depth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pipeline.formats import list_episodes, read_meta, read_rig
from pipeline.geometry.se3 import inverse
from pipeline.store import read_zarr
from pipeline.validate import validate
from pipeline.video import read_video
from sim.tasks import load_world
from sim.contacts import pad_forces_to_world

G = 9.81
TRUTH_ARRAYS = {
    "object_poses": np.float64, "depth": np.float32, "segmentation": np.uint8,
    "pad_forces": np.float64, "pad_poses": np.float64, "demonstrator_pose": np.float64,
    "gripper_opening": np.float64,
}


def _truth(task_dir: Path, episode: str = "000000"):
    return read_zarr(task_dir / "episodes" / episode / "truth" / "truth.zarr")


# ----------------------------------------------------------------------------- layout


def test_layout_and_shapes(sim_episodes):
    cfg = sim_episodes.cfg
    for task, n_eps, context in (("stack", 1, ["brown box"]), ("weight_sort", 2, ["white tray", "black tray"])):
        task_dir = sim_episodes.root / task
        report = validate(task_dir)
        assert report.ok, report.problems
        rig = read_rig(task_dir)
        assert list(rig.cameras) == ["cam0", "cam1"]
        assert np.allclose(rig.T_world_robot_base, np.eye(4)) and rig.tactile_pads == {}
        eps = list_episodes(task_dir)
        assert [e.episode_id for e in eps] == [f"{i:06d}" for i in range(n_eps)]
        for ep in eps:
            meta = read_meta(ep.dir)
            T = cfg.n_frames(task, load_world(task).duration_s)
            assert (meta.task, meta.source, meta.n_frames, meta.fps) == (task, "sim", T, cfg.fps)
            assert meta.prompts.manipulated == "red cup" and list(meta.prompts.context) == context
            raw = json.loads((ep.dir / "meta.json").read_text())
            assert raw["schema"] == "ocra.episode/1" and isinstance(raw["seed"], int)
            for cam in rig.cameras:
                v = read_video(ep.video_path(cam), expected_frames=T)
                assert v.shape == (T, cfg.height, cfg.width, 3)
            sd, sd_attrs = read_zarr(ep.sensor_depth_path)
            assert sd["depth"].dtype == np.uint16 and sd["depth"].shape == (2, T, cfg.height, cfg.width)
            assert sd_attrs == {"cameras": ["cam0", "cam1"], "unit": "mm"}
            tr, attrs = read_zarr(ep.truth_path)
            for name, dtype in TRUTH_ARRAYS.items():
                assert tr[name].dtype == dtype, name
            assert tr["object_poses"].shape == (T, 1 + len(context), 4, 4)
            assert tr["depth"].shape == tr["segmentation"].shape == (2, T, cfg.height, cfg.width)
            assert tr["pad_forces"].shape == (T, 2, 3) and tr["pad_poses"].shape == (T, 2, 4, 4)
            assert tr["demonstrator_pose"].shape == (T, 4, 4) and tr["gripper_opening"].shape == (T,)
            assert attrs["schema"] == "ocra.truth/1" and attrs["cameras"] == ["cam0", "cam1"]
            assert attrs["pads"] == ["left", "right"]
            objs = attrs["objects"]
            assert [o["name"] for o in objs] == ["red cup", *context]
            assert [o["label"] for o in objs] == list(range(1, len(context) + 2))
            assert objs[0]["role"] == "manipulated" and all(o["role"] == "context" for o in objs[1:])
            assert objs[0]["shape"]["type"] == "cylinder" and objs[1]["shape"]["type"] == "box"
            assert set(np.unique(tr["segmentation"])) <= set(range(len(context) + 2))
            # pad frames are rigid, pads face each other (z axes opposite)
            z = tr["pad_poses"][:, :, :3, 2]
            assert np.allclose(np.einsum("ti,ti->t", z[:, 0], z[:, 1]), -1, atol=1e-6)


def test_weight_sort_meta_extra(sim_episodes):
    task_dir = sim_episodes.root / "weight_sort"
    extras = [read_meta(e.dir).extra for e in list_episodes(task_dir)]
    assert [x["weight_class"] for x in extras] == ["empty", "weighted"]
    assert extras[0]["cup_mass_kg"] == pytest.approx(0.05) and extras[1]["cup_mass_kg"] == pytest.approx(0.30)
    for x, ep in zip(extras, list_episodes(task_dir)):
        _, attrs = read_zarr(ep.truth_path)
        assert attrs["objects"][0]["mass_kg"] == pytest.approx(x["cup_mass_kg"])


# ----------------------------------------------------------------------------- determinism


def test_same_seed_identical_truth(sim_episodes):
    ta, tb, _ = sim_episodes.tiny
    a, attrs_a = _truth(ta)
    b, attrs_b = _truth(tb)
    assert set(a) >= set(TRUTH_ARRAYS)
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), name
    assert attrs_a == attrs_b
    sa, _ = read_zarr(ta / "episodes" / "000000" / "depth.zarr")
    sb, _ = read_zarr(tb / "episodes" / "000000" / "depth.zarr")
    assert sa["depth"].tobytes() == sb["depth"].tobytes()
    for f in ("meta.json", "cam0.mp4"):
        assert (ta / "episodes" / "000000" / f).read_bytes() == (tb / "episodes" / "000000" / f).read_bytes()


def test_different_seed_differs(sim_episodes):
    ta, _, tc = sim_episodes.tiny
    a, _ = _truth(ta)
    c, _ = _truth(tc)
    assert a["object_poses"].tobytes() != c["object_poses"].tobytes()
    assert not np.allclose(a["object_poses"][0], c["object_poses"][0])


# ----------------------------------------------------------------------------- geometry


def _cylinder_surface_distance(p: np.ndarray, r: float, hh: float) -> np.ndarray:
    """Unsigned distance of points (N, 3), in the cylinder frame, to the solid's surface."""
    rho = np.hypot(p[:, 0], p[:, 1])
    az = np.abs(p[:, 2])
    outside = np.hypot(np.maximum(rho - r, 0), np.maximum(az - hh, 0))
    inside = np.minimum(r - rho, hh - az)
    return np.where((rho <= r) & (az <= hh), inside, outside)


@pytest.mark.parametrize("task", ["stack", "weight_sort"])
def test_backprojected_cup_depth_lies_on_cup_surface(sim_episodes, task):
    task_dir = sim_episodes.root / task
    rig = read_rig(task_dir)
    tr, attrs = _truth(task_dir)
    shape = attrs["objects"][0]["shape"]
    T = tr["object_poses"].shape[0]
    for c, (name, cam) in enumerate(rig.cameras.items()):
        dists = []
        for f in (0, T // 3, T // 2, T - 1):  # waiting, grasped, carried, placed
            mask = tr["segmentation"][c, f] == 1
            assert mask.sum() > 150, (name, f, mask.sum())
            pts = cam.depth_to_points(tr["depth"][c, f], mask=mask, frame="world")
            T_cup_world = inverse(tr["object_poses"][f, 0])
            local = pts @ T_cup_world[:3, :3].T + T_cup_world[:3, 3]
            dists.append(_cylinder_surface_distance(local, shape["radius"], shape["half_height"]))
        d = np.concatenate(dists)
        assert np.median(d) < 0.002 and np.percentile(d, 95) < 0.002, (name, np.median(d), np.percentile(d, 95))


def test_projected_cup_centre_lands_on_cup_pixels(sim_episodes):
    task_dir = sim_episodes.root / "stack"
    rig = read_rig(task_dir)
    tr, _ = _truth(task_dir)
    for c, cam in enumerate(rig.cameras.values()):
        for f in (0, tr["object_poses"].shape[0] - 1):
            uv, z = cam.project(tr["object_poses"][f, 0, :3, 3])
            u, v = np.round(uv).astype(int)
            assert z > 0 and 0 <= u < cam.width and 0 <= v < cam.height
            assert tr["segmentation"][c, f, v, u] == 1
            # and the cup's pixels surround it: centroid of the mask within a few pixels
            vs, us = np.nonzero(tr["segmentation"][c, f] == 1)
            assert abs(us.mean() - uv[0]) < 4 and abs(vs.mean() - uv[1]) < 6


# ----------------------------------------------------------------------------- outcomes


def _on_top(cup_T: np.ndarray, tgt_T: np.ndarray, half: list[float], cup_hh: float) -> tuple[bool, float]:
    local = tgt_T[:3, :3].T @ (cup_T[:3, 3] - tgt_T[:3, 3])
    inside = bool(np.all(np.abs(local[:2]) < np.asarray(half[:2])))
    gap = local[2] - half[2] - cup_hh
    return inside, gap


def test_stack_cup_ends_on_box(sim_episodes):
    tr, attrs = _truth(sim_episodes.root / "stack")
    cup, box = attrs["objects"][0], attrs["objects"][1]
    last = tr["object_poses"][-1]
    inside, gap = _on_top(last[0], last[1], box["shape"]["half_extents"], cup["shape"]["half_height"])
    assert inside and abs(gap) < 0.004, (inside, gap)
    assert last[0][2, 2] > np.cos(np.radians(10))  # upright
    # it started on the table, away from the box
    first = tr["object_poses"][0]
    assert abs(first[0][2, 3] - cup["shape"]["half_height"]) < 0.003
    assert np.linalg.norm(first[0][:2, 3] - first[1][:2, 3]) > 0.1


def test_weight_sort_cup_ends_in_correct_tray(sim_episodes):
    task_dir = sim_episodes.root / "weight_sort"
    for ep in list_episodes(task_dir):
        meta = read_meta(ep.dir)
        tr, attrs = read_zarr(ep.truth_path)
        names = [o["name"] for o in attrs["objects"]]
        want = "white tray" if meta.extra["weight_class"] == "empty" else "black tray"
        other = "black tray" if want == "white tray" else "white tray"
        last = tr["object_poses"][-1]
        cup_hh = attrs["objects"][0]["shape"]["half_height"]
        k, j = names.index(want), names.index(other)
        inside, gap = _on_top(last[0], last[k], attrs["objects"][k]["shape"]["half_extents"], cup_hh)
        assert inside and abs(gap) < 0.004, (meta.extra, inside, gap)
        wrong, _ = _on_top(last[0], last[j], attrs["objects"][j]["shape"]["half_extents"], cup_hh)
        assert not wrong
        assert meta.extra["demo_success"] is True


# ----------------------------------------------------------------------------- forces


def _held_free_frames(tr: dict, attrs: dict) -> tuple[np.ndarray, np.ndarray]:
    """Frames where the cup hangs in the grasp touching nothing else, and the cup's
    acceleration there (central differences of the truth poses)."""
    cup = tr["object_poses"][:, 0, :3, 3]
    hh = attrs["objects"][0]["shape"]["half_height"]
    tops = [o["shape"]["half_extents"][2] + tr["object_poses"][0, k, 2, 3]
            for k, o in enumerate(attrs["objects"]) if k > 0]
    phase = np.asarray(attrs["phases"])[tr["phase"]]
    lifted = (cup[:, 2] - hh > max(tops + [0.0]) + 0.008) & np.isin(phase, ["lift", "hold", "carry", "place"])
    lifted &= (tr["pad_contact"] == 0).all(axis=1)
    lifted[[0, -1]] = False
    acc = np.zeros_like(cup)
    acc[1:-1] = (cup[2:] - 2 * cup[1:-1] + cup[:-2]) * attrs["fps"] ** 2
    frames = np.nonzero(lifted)[0]
    return frames, acc[frames]


def test_pad_shear_carries_the_cup_weight(sim_episodes):
    """Total pad shear = m |g + a| while held (= m g when the hand is still), both cups."""
    task_dir = sim_episodes.root / "weight_sort"
    masses = []
    for ep in list_episodes(task_dir):
        tr, attrs = read_zarr(ep.truth_path)
        m = attrs["objects"][0]["mass_kg"]
        masses.append(m)
        frames, acc = _held_free_frames(tr, attrs)
        assert len(frames) >= 8, (m, len(frames))
        R = tr["pad_poses"][frames, :, :3, :3]
        f = tr["pad_forces"][frames]
        shear_world = (R[..., 0] * f[..., 1:2] + R[..., 1] * f[..., 2:3]).sum(axis=1)  # (N, 3)
        total = np.linalg.norm(shear_world, axis=1)
        expected = m * np.linalg.norm(acc + [0.0, 0.0, G], axis=1)
        ratio = total / expected
        assert abs(np.median(ratio) - 1) < 0.10, (m, ratio)
        assert np.mean(np.abs(ratio - 1) < 0.15) > 0.8, (m, ratio)
        still = np.linalg.norm(acc, axis=1) < 1.5  # quasi-static: shear = m g
        assert still.sum() >= 2, (m, np.linalg.norm(acc, axis=1))
        assert abs(np.median(total[still]) / (m * G) - 1) < 0.10, (m, total[still], m * G)
        # the force on the pads points down (the cup hangs in the grasp), both pads squeeze
        full = pad_forces_to_world(f, tr["pad_poses"][frames]).sum(axis=1)
        assert np.median(full[:, 2] / expected) < -0.9
        assert (f[..., 0] > 1.0).all()
    assert sorted(masses) == [pytest.approx(0.05), pytest.approx(0.30)]


def test_gripper_opens_closes_and_pads_touch_only_when_grasping(sim_episodes):
    tr, attrs = _truth(sim_episodes.root / "stack")
    opening = tr["gripper_opening"]
    r = attrs["objects"][0]["shape"]["radius"]
    phase = np.asarray(attrs["phases"])[tr["phase"]]
    assert opening[phase == "carry"].max() < 2 * r and opening[phase == "carry"].min() > 2 * r - 0.004
    assert opening[-1] > 2 * r + 0.01  # released
    assert np.all(tr["pad_forces"][phase == "wait"] == 0)
    assert (tr["pad_forces"][phase == "carry", :, 0] > 1.0).all()


# ----------------------------------------------------------------------------- sensor depth


def test_sensor_depth_has_holes_and_noise_but_small_median_error(sim_episodes):
    task_dir = sim_episodes.root / "weight_sort"
    for ep in list_episodes(task_dir):
        sd, _ = read_zarr(ep.sensor_depth_path)
        tr, _ = read_zarr(ep.truth_path, ["depth", "segmentation"])
        mm = sd["depth"].astype(np.float64)
        truth_mm = tr["depth"].astype(np.float64) * 1000
        holes = mm == 0
        assert 0.003 < holes.mean() < 0.3, holes.mean()
        err = (mm - truth_mm)[~holes]
        assert np.median(np.abs(err)) < 2.0, np.median(np.abs(err))
        assert np.abs(err).std() > 0.3 and np.mean(np.abs(err) > 1.0) > 0.1  # noisy, not just rounded
        # the black tray (dark) loses far more pixels than the scene as a whole
        black = tr["segmentation"] == 3
        assert holes[black].mean() > 2 * holes.mean()
        # noise grows with distance (z^2 law): far pixels are noisier than near ones
        z = truth_mm[~holes]
        near, far = np.abs(err[z < 600]), np.abs(err[z > 900])
        assert np.percentile(far, 90) > np.percentile(near, 90)
