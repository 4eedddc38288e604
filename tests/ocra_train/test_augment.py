import numpy as np
import pytest
import torch

from ocra_train.augment import TACTILE_FEATURES_MIRRORED, mirror_camera_pairs, mirror_force_fields, mirror_x
from ocra_train.config import TrainParams
from ocra_policy.observation import ACTION, POINT_CLOUD, STATE, TACTILE, TACTILE_FEATURES, image_key
from pipeline.actions import actions_from_poses, pose_to_state
from pipeline.geometry.se3 import make_T, so3_exp

M = np.diag([-1.0, 1.0, 1.0, 1.0])


def test_mirror_matches_the_reflected_trajectory():
    """Mirroring a window equals building its states and actions from the reflected poses M T M."""
    rng = np.random.default_rng(0)
    poses = np.stack([make_T(so3_exp(rng.normal(size=3) * 0.5), rng.uniform(-0.2, 0.2, 3)) for _ in range(6)])
    force = rng.uniform(3, 8, 6)
    reflected = M @ poses @ M
    assert np.allclose(np.linalg.det(reflected[:, :3, :3]), 1.0)  # still proper rotations
    pts = np.c_[rng.normal(size=(50, 3)), rng.integers(1, 4, (50, 1))]
    batch = {
        STATE: torch.tensor(pose_to_state(poses)[None]),
        ACTION: torch.tensor(actions_from_poses(poses, force)[None]),
        POINT_CLOUD: torch.tensor(pts[None]),
        TACTILE_FEATURES: torch.ones(1, 2, 8),
        TACTILE_FEATURES_MIRRORED: torch.full((1, 2, 8), 2.0),
    }
    out = mirror_x(batch, torch.tensor([True]))
    np.testing.assert_allclose(out[STATE][0].numpy(), pose_to_state(reflected), atol=1e-12)
    np.testing.assert_allclose(out[ACTION][0].numpy(), actions_from_poses(reflected, force), atol=1e-12)
    np.testing.assert_allclose(out[POINT_CLOUD][0, :, 0].numpy(), -pts[:, 0])
    np.testing.assert_array_equal(out[POINT_CLOUD][0, :, 3].numpy(), pts[:, 3])  # labels kept
    assert torch.equal(out[TACTILE_FEATURES], batch[TACTILE_FEATURES_MIRRORED])  # the mirrored fields' features
    assert TACTILE_FEATURES_MIRRORED not in out
    with pytest.raises(ValueError, match="mirrored twin"):
        mirror_x({TACTILE_FEATURES: torch.ones(1, 2, 8)}, torch.tensor([True]))


def test_mirror_only_the_chosen_windows():
    x = torch.randn(3, 2, 9)
    out = mirror_x({STATE: x}, torch.tensor([False, True, False]))
    assert torch.equal(out[STATE][[0, 2]], x[[0, 2]])
    assert torch.equal(out[STATE][1, :, 0], -x[1, :, 0])
    with pytest.raises(ValueError, match="observation.state"):
        mirror_x({STATE: torch.randn(2, 2, 7)}, torch.tensor([True, True]))


def test_mirror_fraction_is_validated_per_task():
    assert TrainParams(mirror_x={"default": 0.0, "stack": 0.5}).mirror_for("stack") == 0.5
    assert TrainParams(mirror_x={"default": 0.0, "stack": 0.5}).mirror_for("weight_sort") == 0.0
    with pytest.raises(ValueError, match="mirror_x.stack"):
        TrainParams(mirror_x={"default": 0.0, "stack": 1.5})
    with pytest.raises(ValueError, match="default"):
        TrainParams(mirror_x={"stack": 0.5})
    # one fraction for every task, as train.steps takes one count
    assert TrainParams(mirror_x=0.5).mirror_for("pour") == 0.5 and TrainParams(mirror_x=0).mirror_for("pour") == 0.0
    for bad in (1.5, "half", True):
        with pytest.raises(ValueError, match=r"^mirror_x: a fraction of windows in \[0, 1\]"):
            TrainParams(mirror_x=bad)


def test_mirror_fraction_per_variant_and_in_the_run_hash(tmp_path):
    from ocra_policy.config import PolicyConfig
    from ocra_train.train import mirror_fraction, run_hash

    (tmp_path / "data.bin").write_bytes(b"x")
    on = TrainParams(mirror_x={"default": 0.0, "stack": 0.5})
    cloud, rgb = PolicyConfig(task="stack", tactile="none"), PolicyConfig(task="stack", tactile="none", obs="rgb")
    touch = PolicyConfig(task="stack", tactile="scratch")
    for config in (cloud, rgb, touch):  # alike for every variant
        assert mirror_fraction(config, on) == 0.5
        assert run_hash(config, on, tmp_path) != run_hash(config, TrainParams(), tmp_path)
    other = PolicyConfig(task="weight_sort", tactile="scratch")
    assert mirror_fraction(other, on) == 0.0
    assert run_hash(other, on, tmp_path) == run_hash(other, TrainParams(), tmp_path)  # unmirrored: same run


def _project(cam, p):
    x = np.linalg.inv(cam.T_world_cam) @ np.r_[p, 1.0]
    u = cam.K @ (x[:3] / x[2])
    return u[:2]


def test_the_rig_cameras_are_mirror_twins_and_a_flipped_image_is_the_twins_view():
    """Default rig (simulate.rig: parallel): cam0 and cam1 are each other's twin; a world point seen by
    cam0 at column u is seen reflected by cam1 at column W - 1 - u, same row (within a pixel).
    So a flipped cam0 image is what cam1 sees of the reflected scene."""
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    world = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
    try:
        rig = world.rig()
    finally:
        world.close()
    assert mirror_camera_pairs(rig) == {"cam0": "cam1", "cam1": "cam0"}
    rng = np.random.default_rng(0)
    M3 = np.diag([-1.0, 1.0, 1.0])
    for p in rng.uniform([-0.2, -0.15, 0.0], [0.2, 0.2, 0.15], (20, 3)):
        for a, b in (("cam0", "cam1"), ("cam1", "cam0")):
            u, v = _project(rig.cameras[a], p)
            u2, v2 = _project(rig.cameras[b], M3 @ p)
            assert abs(u2 - (rig.cameras[a].width - 1 - u)) < 1.0 and abs(v2 - v) < 1e-6, (a, p)
    # a rig without twins can't mirror its images
    import dataclasses

    from pipeline.formats import Rig

    moved = dataclasses.replace(rig.cameras["cam1"], T_world_cam=rig.cameras["cam1"].T_world_cam @ np.diag([1, 1, 1, 1.0]))
    T = moved.T_world_cam.copy()
    T[0, 3] += 0.05
    with pytest.raises(ValueError, match="cam0 has no mirror twin"):
        mirror_camera_pairs(Rig(cameras={"cam0": rig.cameras["cam0"], "cam1": dataclasses.replace(moved, T_world_cam=T)}))


def test_mirrored_images_are_the_twin_cameras_flipped():
    imgs = {c: torch.randint(0, 255, (2, 2, 6, 5, 3), dtype=torch.uint8) for c in ("cam0", "cam1")}
    batch = {image_key(c): v for c, v in imgs.items()}
    out = mirror_x(batch, torch.tensor([True, False]), {"cam0": "cam1", "cam1": "cam0"})
    assert torch.equal(out[image_key("cam0")][0], imgs["cam1"][0].flip(-2))  # columns reversed
    assert torch.equal(out[image_key("cam1")][0], imgs["cam0"][0].flip(-2))
    assert torch.equal(out[image_key("cam0")][1], imgs["cam0"][1])  # not chosen: as recorded
    assert torch.equal(out[image_key("cam0")][0, 0, 2, 0], imgs["cam1"][0, 0, 2, 4])
    with pytest.raises(ValueError, match="camera_pairs"):
        mirror_x(batch, torch.tensor([True, False]))


def test_mirrored_force_fields_are_the_reflected_grasps_pads():
    """Put a contact (point and force on a pad) on the simulated robot gripper's left pad,
    reflect the whole grasp through x = 0 (hand pose M T M, contact M q, force M F), and read it
    on the reflected hand's pads from the model's own pad frames: the field must be
    mirror_force_fields of the original (pads swapped, rows reversed, shear_y negated)."""
    from sim.config import SimConfig
    from sim.robot_env import RobotWorld

    world = RobotWorld("stack", 100_002, SimConfig(distractors=(2, 2)))
    try:
        def site(name):
            import mujoco

            i = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, name)
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = world.data.site_xmat[i].reshape(3, 3), world.data.site_xpos[i]
            return T

        T_hand = site(world.spec.tcp_site)
        T_hand_pad = [np.linalg.inv(T_hand) @ site(s) for s in world.spec.pad_sites]  # left, right
    finally:
        world.close()
    h, w, cell = 6, 8, 0.004

    def field(T_world_hand, pad, q, F):
        """The (2, 3, h, w) field of one contact at world point q with force F on `pad`."""
        T_pad = T_world_hand @ T_hand_pad[pad]
        R, c = T_pad[:3, :3], T_pad[:3, 3]
        x, y, z = R.T @ (q - c)
        assert abs(z) < 1e-9  # on the pad's surface
        i, j = int(np.floor(y / cell + h / 2)), int(np.floor(x / cell + w / 2))
        out = np.zeros((2, 3, h, w))
        fx, fy, fz = R.T @ F
        out[pad, :, i, j] = [-fz, fx, fy]  # normal = compression, shear_x, shear_y
        return out

    rng = np.random.default_rng(1)
    M4 = np.diag([-1.0, 1.0, 1.0, 1.0])
    for _ in range(5):
        yaw = rng.uniform(-np.pi, np.pi)
        T = np.eye(4)
        T[:3, :3] = [[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]]
        T[:3, 3] = rng.uniform(-0.2, 0.2, 3)
        T_left = T @ T_hand_pad[0]
        q = T_left[:3, :3] @ np.r_[rng.uniform(-0.012, 0.012), rng.uniform(-0.01, 0.01), 0.0] + T_left[:3, 3]
        F = T_left[:3, :3] @ np.r_[rng.normal(size=2), -abs(rng.normal()) - 0.5]  # pressing into the pad
        original = field(T, 0, q, F)
        reflected = field(M4 @ T @ M4, 1, (M4 @ np.r_[q, 1])[:3], M4[:3, :3] @ F)
        got = mirror_force_fields(torch.tensor(original)).numpy()
        np.testing.assert_allclose(got, reflected, atol=1e-12)
        assert got[1, 0].sum() == pytest.approx(original[0, 0].sum())  # normal and shear_x kept
        assert got[1, 1].sum() == pytest.approx(original[0, 1].sum())
        assert got[1, 2].sum() == pytest.approx(-original[0, 2].sum())  # shear_y flips
    # in a batch: only the chosen windows
    tac = torch.randn(3, 2, 2, 3, h, w)
    out = mirror_x({TACTILE: tac}, torch.tensor([False, True, False]))[TACTILE]
    assert torch.equal(out[1], mirror_force_fields(tac[1])) and torch.equal(out[[0, 2]], tac[[0, 2]])
    assert torch.equal(mirror_force_fields(mirror_force_fields(tac)), tac)  # an involution


def test_mirrored_training_runs_for_rgb_and_tactile_variants(tmp_path):
    """dp_rgb mirrors its images through the rig's camera twins; ours mirrors its pads through
    a second feature cache of the mirrored fields (tiny sizes, a few steps)."""
    from ocra_train import train as train_mod
    from ocra_train.synthetic import build_synthetic_dataset, tiny_policy_params, tiny_train_params, write_tiny_tactile_encoder
    from pipeline.formats import read_rig

    ds = build_synthetic_dataset(tmp_path, "toy", episodes=2, n_frames=10)
    rig = read_rig(tmp_path / "data" / "raw" / "toy")  # synthetic cameras on x = 0: each its own twin
    enc = write_tiny_tactile_encoder(tmp_path / "enc")
    policy, train = tiny_policy_params(enc), tiny_train_params(steps=2, mirror_x={"default": 0.5}, val_every=2, log_every=1)
    seen = []
    real = train_mod.mirror_x
    train_mod.mirror_x = lambda batch, rows, pairs=None: (seen.append((set(batch), pairs)), real(batch, rows, pairs))[1]
    try:
        for variant in ("dp_rgb", "ours"):
            s = train_mod.train_variant(ds, tmp_path / variant, policy, train, "toy", variant, rig=rig)
            assert s["steps"] == 2 and np.isfinite(s["final_train_loss"])
    finally:
        train_mod.mirror_x = real
    rgb_keys, rgb_pairs = seen[0]
    assert {image_key("cam0"), image_key("cam1")} <= rgb_keys and rgb_pairs == {"cam0": "cam0", "cam1": "cam1"}
    tac_keys, _ = seen[-1]
    assert {TACTILE_FEATURES, TACTILE_FEATURES_MIRRORED} <= tac_keys


def test_an_rgb_variant_refuses_to_mirror_episodes_with_their_own_rig(tmp_path, monkeypatch):
    from ocra_policy.config import PolicyConfig
    from ocra_train.train import camera_mirror_pairs

    monkeypatch.chdir(tmp_path)  # raw_dir is data/raw/<task> under the working directory
    (tmp_path / "data/raw/stack/episodes/000003").mkdir(parents=True)
    (tmp_path / "data/raw/stack/episodes/000003/rig.json").write_text("{}")
    config = PolicyConfig(task="stack", obs="rgb")
    with pytest.raises(ValueError, match=r"1 episode\(s\) of data/raw/stack \(e.g. 000003\) have their own rig.json"):
        camera_mirror_pairs(config, 0.5, None)
    assert camera_mirror_pairs(config, 0.0, None) is None  # no mirroring asked: nothing to refuse
    # the clouds mirror in the world frame, whatever the rig
    assert camera_mirror_pairs(PolicyConfig(task="stack", obs="object_cloud"), 0.5, None) is None
