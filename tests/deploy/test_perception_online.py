"""The online mask tracker is the batch classical tracker fed one frame at a time."""

import numpy as np

from deploy.perception_online import _OnlineTrack
from pipeline.masks.classical import track
from pipeline.masks.config import ClassicalParams


def _candidates(seed: int = 0) -> np.ndarray:
    """A box moving right, hidden for three frames, a same-coloured speck appearing later, noise."""
    rng = np.random.default_rng(seed)
    c = np.zeros((30, 64, 64), bool)
    for t in range(30):
        c[t, 20:40, 10 + t:22 + t] = t not in (8, 9, 10)
        if t > 15:
            c[t, 5:9, 50:60] = True
        c[t] ^= rng.random((64, 64)) < 0.02
    return c


def test_online_track_matches_the_batch_track_frame_by_frame():
    p = ClassicalParams()
    cands = _candidates()
    masks, lost = track(cands, p)
    assert lost == [8, 9, 10] and masks[20].any()
    online = _OnlineTrack(p)
    got = np.stack([online.step(c) for c in cands])
    np.testing.assert_array_equal(got, masks)


def test_online_track_acquires_once_the_object_shows():
    p = ClassicalParams()
    cands = _candidates()
    cands[:3] = False  # nothing there yet: the online tracker keeps trying to acquire
    online = _OnlineTrack(p)
    got = [online.step(c) for c in cands]
    assert not any(g.any() for g in got[:3])
    expected, _ = track(cands[3:], p)
    np.testing.assert_array_equal(np.stack(got[3:]), expected)


def _stack_world():
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    return RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))


def test_skipping_the_scene_cloud_leaves_the_object_cloud_as_it_was():
    """A policy that never reads the scene cloud gets the very object cloud, masks and visibility."""
    from deploy.config import DeployParams
    from deploy.interfaces import make_adapter
    from deploy.perception_online import OnlinePerception

    w = _stack_world()
    try:
        rig, p = w.rig(), DeployParams()
        rgbs = {c: make_adapter("camera", "sim", p, world=w, camera=c).read()[1] for c in rig.camera_names}
        full = OnlinePerception(rig, w.scene.prompts).step(rgbs, seed=3)
        lean = OnlinePerception(rig, w.scene.prompts, scene_cloud=False).step(rgbs, seed=3)
    finally:
        w.close()
    assert full.visible and lean.visible and lean.scene_cloud is None and len(full.scene_cloud)
    np.testing.assert_array_equal(lean.point_cloud, full.point_cloud)
    np.testing.assert_array_equal(lean.labels, full.labels)


def test_sensor_depth_and_per_view_stereo_online_place_the_cup_in_a_novel_view():
    """A camera moved far from its partner (the paper's novel view): OpenCV's rectification of
    the pair holds no source pixel, so stereo framed per view (pipeline.depth.stereo) does the
    matching; the depth cameras' own frames (depth.backend=sensor) place the cup too."""
    from dataclasses import replace

    import pytest

    from deploy.config import DeployParams
    from deploy.evaluation_params import CameraOverride
    from deploy.interfaces import DepthCamera, make_adapter
    from deploy.perception_online import OnlinePerception
    from pipeline.depth.config import DepthParams
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    novel = CameraOverride("cam1", (0.40, -0.32, 0.30), (0.10, 0.02, 0.02), 40.0)
    w = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)), novel)
    try:
        rig, p = w.rig(), DeployParams()
        cams = {c: make_adapter("camera", "sim", p, world=w, camera=c) for c in rig.camera_names}
        assert all(isinstance(c, DepthCamera) for c in cams.values())
        rgbs = {c: cam.read()[1] for c, cam in cams.items()}
        depths = {c: cam.read_depth()[1] for c, cam in cams.items()}
        cup = w.object_poses()[0][:3, 3]
        stereo = OnlinePerception(rig, w.scene.prompts).step(rgbs, seed=3)
        sensor_p = replace(DepthParams(), backend="sensor")
        online = OnlinePerception(rig, w.scene.prompts, depth_params=sensor_p)
        sensed = online.step(rgbs, seed=3, depths=depths)
        with pytest.raises(ValueError, match="no depth frame for cam0, cam1"):
            online.step(rgbs, seed=3)
        with pytest.raises(ValueError, match="does not run online"):
            OnlinePerception(rig, w.scene.prompts, depth_params=replace(DepthParams(), backend="vggt"))
    finally:
        w.close()
    assert stereo.visible and sensed.visible
    # the cup's points sit on the cup: within its radius (33 mm) and height of its centre
    assert np.linalg.norm(np.median(sensed.manipulated, axis=0)[:2] - cup[:2]) < 0.03
    # stereo: 43 points against the sensor's 512, and in this scene the cup starts partly
    # outside the novel view; its median lands 32 mm off the centre (on the cup's visible
    # side, 33 mm), where OpenCV's framing gave no point at all
    assert np.linalg.norm(np.median(stereo.manipulated, axis=0)[:2] - cup[:2]) < 0.045
    assert all(d.dtype == np.float32 and 0.3 < np.median(d[d > 0]) < 1.5 for d in depths.values())


def test_the_worlds_sensor_depth_is_seeded_cached_and_holed():
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    frames = []
    for _ in range(2):
        w = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
        try:
            rgb = w.render().copy()  # the colour pass alone (what a stereo step reads) ...
            d = w.sensor_depth()  # ... then the same instant's depth is rendered when asked for
            assert w.sensor_depth() is d  # same sim time: the same frame
            np.testing.assert_array_equal(w.render(), rgb)
            w.advance(0.05)
            frames.append((d, w.sensor_depth()))
        finally:
            w.close()
    (a0, a1), (b0, b1) = frames
    np.testing.assert_array_equal(a0, b0)  # the trial's seed fixes the noise
    np.testing.assert_array_equal(a1, b1)
    assert not np.array_equal(a0, a1)  # a new frame draws new noise
    assert a0.shape[0] == 2 and 0 < (a0 == 0).mean() < 0.5  # holes, but mostly returns


def test_both_pads_in_one_force_batch_match_one_pad_at_a_time():
    from deploy.perception_online import OnlineTactile
    from pipeline.tactile.force_model import AnalyticForceModel

    rng = np.random.default_rng(0)
    ref = (rng.random((2, 240, 320)) * 255).astype(np.uint8)
    moved = np.stack([np.roll(ref[0], 2, axis=1), np.roll(ref[1], -1, axis=0)])
    model = AnalyticForceModel(0.002, 0.0, 0.0, 0.8)
    per_pad, batched = OnlineTactile(model, 8), OnlineTactile(model, 8)
    for frames in (ref, moved):
        one = {pad: per_pad.step(pad, frames[i]) for i, pad in enumerate(("left", "right"))}
        both = batched.step_pads({"left": frames[0], "right": frames[1]})
        assert list(both) == ["left", "right"]
        for pad in one:
            np.testing.assert_allclose(both[pad], one[pad], atol=1e-6)
    assert np.abs(both["left"]).sum() > 0  # the moved frames load the pads


def test_a_tasks_perception_params_reach_the_online_clouds():
    """tasks.sweep.params (clouds.mask_erode_px: 0) is what the loop perceives with, as the
    stages did: the broom's thin handle keeps its pixels, so its cloud has more points."""
    from deploy.config import DeployParams
    from deploy.interfaces import make_adapter
    from deploy.perception_online import OnlinePerception
    from pipeline.tasks import task_spec
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    params = task_spec("sweep").params
    assert params.get("clouds.mask_erode_px") == 0
    w = RobotWorld("sweep", 102_000, SimConfig(distractors=(1, 1)))
    try:
        rig = w.rig()
        rgbs = {c: make_adapter("camera", "sim", DeployParams(), world=w, camera=c).read()[1] for c in rig.camera_names}
        shared = OnlinePerception(rig, w.scene.prompts, scene_cloud=False)
        mine = OnlinePerception(rig, w.scene.prompts, scene_cloud=False, task_params=params)
        assert shared.cloud_p.mask_erode_px > 0 and mine.cloud_p.mask_erode_px == 0
        n_shared, n_mine = (len(p.step(rgbs, seed=3).manipulated) for p in (shared, mine))
    finally:
        w.close()
    assert n_mine > n_shared, (n_mine, n_shared)


def test_one_camera_with_sensor_depth_perceives_the_cup_and_stereo_refuses_it():
    """cameras=("cam0",) (a task's tasks.<task>.cameras): sensor depth from cam0 alone places
    the cup, its labels hold one view, and cam1's frames are not needed; stereo needs two."""
    from dataclasses import replace

    import pytest

    from deploy.config import DeployParams
    from deploy.interfaces import make_adapter
    from deploy.perception_online import OnlinePerception
    from pipeline.depth.config import DepthParams
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    w = RobotWorld("stack", 100_001, SimConfig(distractors=(2, 2)))
    try:
        rig, p = w.rig(), DeployParams()
        cam0 = make_adapter("camera", "sim", p, world=w, camera="cam0")
        cup = w.object_poses()[0][:3, 3]
        sensor_p = replace(DepthParams(), backend="sensor")
        one = OnlinePerception(rig, w.scene.prompts, depth_params=sensor_p, cameras=("cam0",))
        frame = one.step({"cam0": cam0.read()[1]}, seed=3, depths={"cam0": cam0.read_depth()[1]})
        with pytest.raises(ValueError, match="stereo depth needs two cameras"):
            OnlinePerception(rig, w.scene.prompts, cameras=("cam0",))
        with pytest.raises(ValueError, match=r"online perception: cameras: \['cam7'\] not in the rig"):
            OnlinePerception(rig, w.scene.prompts, depth_params=sensor_p, cameras=("cam7",))
    finally:
        w.close()
    assert one.cams == ["cam0"] and frame.labels.shape[0] == 1 and frame.visible
    assert np.linalg.norm(np.median(frame.manipulated, axis=0)[:2] - cup[:2]) < 0.03


def test_fused_depth_online_keeps_the_sensor_and_falls_back_on_stereo_in_its_holes():
    """depth.backend=fused online: with the depth cameras' frames the cup is where the sensor
    puts it; where the sensor returns nothing at all, stereo's depth still places it."""
    from dataclasses import replace

    import pytest

    from deploy.config import DeployParams
    from deploy.interfaces import make_adapter
    from deploy.perception_online import OnlinePerception
    from pipeline.depth.config import DepthParams
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    w = RobotWorld("stack", 100_001, SimConfig(distractors=(2, 2)))
    try:
        rig, p = w.rig(), DeployParams()
        cams = {c: make_adapter("camera", "sim", p, world=w, camera=c) for c in rig.camera_names}
        rgbs = {c: cam.read()[1] for c, cam in cams.items()}
        depths = {c: cam.read_depth()[1] for c, cam in cams.items()}
        cup = w.object_poses()[0][:3, 3]
        fused_p = replace(DepthParams(), backend="fused")
        online = OnlinePerception(rig, w.scene.prompts, depth_params=fused_p)
        assert online.needs_depth and online.pair is not None
        both = online.step(rgbs, seed=3, depths=depths)
        blind = online.step(rgbs, seed=3, depths={c: np.zeros_like(d) for c, d in depths.items()})
        stereo = OnlinePerception(rig, w.scene.prompts).step(rgbs, seed=3)
        with pytest.raises(ValueError, match="depth.backend=fused, but no depth frame for cam1"):
            online.step(rgbs, seed=3, depths={"cam0": depths["cam0"]})
    finally:
        w.close()
    assert both.visible and blind.visible
    assert np.linalg.norm(np.median(both.manipulated, axis=0)[:2] - cup[:2]) < 0.03
    # a blind sensor leaves stereo's depth alone: the same cloud as stereo's
    assert np.array_equal(blind.point_cloud, stereo.point_cloud)
