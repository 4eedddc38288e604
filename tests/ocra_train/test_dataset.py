"""Dataset: actions from poses, episode split, train-only statistics, windows and padding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ocra_train.dataset import split_episodes
from ocra_policy.normalize import compute_stats
from ocra_policy.observation import ACTION, POINT_CLOUD, SCENE_CLOUD, STATE, TACTILE, image_key
from ocra_train.synthetic import build_synthetic_dataset
from ocra_train.windows import PolicyDataset, open_dataset, read_stats, window_indices
from pipeline import store


def test_split_is_by_episode_and_deterministic():
    train, val = split_episodes(12, 0.2, seed=0)
    assert len(val) == 2 and sorted(train + val) == list(range(12)) and not set(train) & set(val)
    assert (train, val) == split_episodes(12, 0.2, seed=0)
    assert split_episodes(3, 0.1, 0)[1] != []  # at least one held-out episode
    assert split_episodes(1, 0.2, 0) == ([0], [])


def test_windows_pad_by_repeating_episode_edges():
    ends = np.array([5, 12])  # episodes of 5 and 7 frames
    w = window_indices(ends, [0, 1], horizon=4, n_obs_steps=2, n_action_steps=3)
    # episode 0: starts -1 .. 5-4+3-1 = 3 -> 5 windows
    np.testing.assert_array_equal(w[0], [0, 0, 1, 2])  # pad before: first frame repeated
    np.testing.assert_array_equal(w[4], [3, 4, 4, 4])  # pad after: last frame repeated
    assert len(w) == 5 + 7
    assert w[5:].min() >= 5 and w[:5].max() <= 4  # never crosses an episode boundary
    current = w[:, 1]  # every frame is the current step of some window
    assert set(current[:5]) == set(range(5)) and set(current[5:]) == set(range(5, 12))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    return build_synthetic_dataset(root, "toy", episodes=5, n_frames=16)


def test_dataset_layout_split_and_train_only_stats(dataset):
    group, attrs = open_dataset(dataset)
    assert attrs["episode_ids"] == ["000000", "000001", "000002", "000003", "000004"]
    assert len(attrs["val_episodes"]) == 1 and attrs["has_tactile"] and attrs["n_pads"] == 2
    ends = group["meta/episode_ends"][...]
    np.testing.assert_array_equal(ends, [16, 32, 48, 64, 80])
    assert group[f"data/{POINT_CLOUD}"].shape == (80, 64, 4)
    assert group[f"data/{SCENE_CLOUD}"].shape == (80, 96, 3)
    assert group[f"data/{image_key('cam0')}"].shape == (80, 32, 32, 3)
    assert group[f"data/{TACTILE}"].shape == (80, 2, 3, 12, 16)
    assert group[f"data/{STATE}"].shape == (80, 9) and group[f"data/{ACTION}"].shape == (80, 10)
    starts = np.concatenate([[0], ends[:-1]])
    train_frames = np.concatenate([np.arange(starts[e], ends[e]) for e in attrs["train_episodes"]])
    actions = group[f"data/{ACTION}"][...]
    stats = read_stats(dataset)
    expected = compute_stats(actions[train_frames])
    for k in ("min", "max", "mean"):
        np.testing.assert_allclose(stats[ACTION][k], expected[k], rtol=1e-5, atol=1e-6)
    # the held-out episode differs, so its frames would have changed the statistics
    assert not np.allclose(compute_stats(actions)["mean"], stats[ACTION]["mean"])


def test_policy_dataset_batches(dataset):
    keys = [POINT_CLOUD, TACTILE, STATE, ACTION]
    train = PolicyDataset(dataset, "train", keys, horizon=8, n_obs_steps=2, n_action_steps=4)
    val = PolicyDataset(dataset, "val", keys, horizon=8, n_obs_steps=2, n_action_steps=4)
    per_episode = 16 - 8 + 1 + 3 + 1  # starts -1 .. 16-8+4-1
    assert len(train) == 4 * per_episode and len(val) == per_episode
    b = train.batch(torch.arange(3))
    assert b[POINT_CLOUD].shape == (3, 2, 64, 4) and b[TACTILE].shape == (3, 2, 2, 3, 12, 16)
    assert b[STATE].shape == (3, 2, 9) and b[ACTION].shape == (3, 8, 10)
    first = train.windows[0]
    assert first[0] == first[1]  # the first window repeats the episode's first frame
    assert set(train.frames().tolist()).isdisjoint(val.frames().tolist())


def test_missing_inputs_are_named(tmp_path):
    from ocra_train.config import DatasetParams
    from ocra_train.dataset import DatasetError, build_dataset, episode_sources
    from ocra_train.synthetic import write_synthetic_artifacts
    from pipeline.formats import list_episodes

    dirs = write_synthetic_artifacts(tmp_path, "toy", episodes=2, n_frames=8)
    bad = dirs["trajectories"] / "000001.zarr"
    poses = store.read_zarr(bad)[0]["poses"][:-1]
    store.write_zarr(bad, {"poses": poses})
    sources = episode_sources(list_episodes(dirs["raw"]), dirs["clouds"], dirs["trajectories"], dirs["tactile_forces"])
    with pytest.raises(DatasetError, match="object_cloud.*7"):
        build_dataset(sources, tmp_path / "out.zarr", DatasetParams(), "toy")


def test_rotation_none_keeps_the_first_orientation_and_the_label_error_is_measured(tmp_path):
    from ocra_train.config import DatasetParams
    from ocra_train.dataset import build_dataset, episode_sources, label_position_error_mm
    from ocra_train.synthetic import write_synthetic_artifacts
    from pipeline.formats import list_episodes

    dirs = write_synthetic_artifacts(tmp_path, "toy", episodes=2, n_frames=12)
    sources = episode_sources(list_episodes(dirs["raw"]), dirs["clouds"], dirs["trajectories"], dirs["tactile_forces"])
    params = DatasetParams(image_size=32, n_points=64, n_scene_points=96)
    states = {}
    for mode in ("registered", "none"):  # the task's spec picks the mode (tasks.<task>.rotation)
        out = tmp_path / f"{mode}.zarr"
        build_dataset(sources, out, params, "toy", rotation=mode)
        group, attrs = open_dataset(out)
        assert attrs["rotation"] == mode
        states[mode] = group[f"data/{STATE}"][...]
    assert np.ptp(states["registered"][:, 3:], axis=0).max() > 1e-3  # the synthetic object turns
    assert np.ptp(states["none"][:, 3:], axis=0).max() < 1e-6  # ... unless rotation is "none"
    np.testing.assert_allclose(states["none"][:, :3], states["registered"][:, :3], atol=1e-6)
    with pytest.raises(ValueError, match="rotation must be one of registered, yaw, none"):
        build_dataset(sources, tmp_path / "bad.zarr", params, "toy", rotation="tilted")
    # the label error: worst distance between the labelled and the true displacement from frame 0
    truth = np.tile(np.eye(4), (3, 1, 1))
    truth[:, 0, 3] = [0.0, 0.01, 0.02]
    est = truth.copy()
    est[:, :3, 3] += [0.5, 0.0, 0.0]  # another origin: the same displacements
    est[2, 1, 3] += 0.003
    assert label_position_error_mm(est, truth) == pytest.approx(3.0)


def _rot(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def test_heading_track_keeps_the_turn_about_z_drops_the_tilt_and_unwraps_by_the_period():
    """rotation: yaw (a tool held upright): each frame keeps its turn about the world's z since
    frame 0, on frame 0's orientation; a tilt is dropped; a two-faced tool's half-turn flip of
    the registration is unwrapped with period 180, and the label's heading error is measured."""
    from ocra_train.dataset import heading_error_deg, heading_track

    R0 = _rot("xyz", [5.0, -3.0, 40.0])
    turns = [_rot("z", 0.0), _rot("z", 30.0), _rot("x", 8.0) @ _rot("z", -50.0), _rot("y", 6.0)]
    R = np.stack([T @ R0 for T in turns])
    out = heading_track(R)
    np.testing.assert_allclose(out[0], R0, atol=1e-9)
    np.testing.assert_allclose(out[1], R[1], atol=1e-9)  # a pure yaw passes unchanged
    np.testing.assert_allclose(out[2], _rot("z", -50.0) @ R0, atol=1e-3)  # the tilt is gone
    np.testing.assert_allclose(out[3], R0, atol=1e-9)  # a tilt alone: no turn
    assert np.allclose(np.linalg.det(out), 1.0)
    # a steady turn of 10 deg a frame to 150 deg, the registration flipped by 180 from frame 8 on
    true = np.stack([_rot("z", 10.0 * t) for t in range(16)])
    seen = np.stack([_rot("z", 10.0 * t + (180.0 if t >= 8 else 0.0)) for t in range(16)])
    np.testing.assert_allclose(heading_track(seen, period_deg=180.0), true, atol=1e-9)
    assert not np.allclose(heading_track(seen), true, atol=1e-3)  # an asymmetric object keeps the flip
    smooth = heading_track(true, window=5)  # a moving average of a steady turn is the turn (ends held)
    np.testing.assert_allclose(smooth[2:-2], true[2:-2], atol=1e-9)
    poses, truth = np.tile(np.eye(4), (16, 1, 1)), np.tile(np.eye(4), (16, 1, 1))
    poses[:, :3, :3], truth[:, :3, :3] = seen, true
    assert heading_error_deg(poses, truth, 180.0) < 1e-6
    assert abs(heading_error_deg(poses, truth) - 90.0) < 1e-6  # half the frames 180 off: median of 0s and 180s
