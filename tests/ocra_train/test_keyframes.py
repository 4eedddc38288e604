"""Keyframe-focused sampling (ocra_train/keyframes.py, `train.keyframe_repeat`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from ocra_train.config import TrainParams
from ocra_train.keyframes import epoch_rows, keyframe_rows, window_surprise
from ocra_train.train import _batch_rows
from ocra_train.windows import window_indices


def _states(x: np.ndarray) -> np.ndarray:
    s = np.zeros((len(x), 9))
    s[:, 0] = x
    return s


def test_surprise_is_zero_on_steady_motion_and_peaks_where_the_object_starts_moving():
    # 30 frames at rest, then 30 at 1 cm a frame: one episode
    x = np.r_[np.zeros(30), 0.01 * np.arange(1, 31)]
    windows = window_indices(np.array([60]), [0], horizon=12, n_obs_steps=2, n_action_steps=8)
    s = window_surprise(_states(x), windows, n_obs_steps=2, n_action_steps=8)
    now = windows[:, 1]  # each window's current frame
    assert np.allclose(s[(now >= 31) & (now <= 50)], 0.0)  # moving steadily: the velocity predicts it
    assert np.allclose(s[now <= 21], 0.0)  # at rest, and the chunk stays at rest
    onset = s[(now >= 22) & (now <= 29)]
    assert onset.max() == pytest.approx(0.08) and np.all(onset > 0)  # still, then 8 cm in the chunk
    assert set(now[keyframe_rows(s, 0.8)]) <= set(range(22, 30)) | set(range(52, 60))  # and the end's stop


def test_a_window_at_the_episodes_start_sees_no_velocity():
    x = 0.01 * np.arange(20)  # moving from the first frame on
    windows = window_indices(np.array([20]), [0], horizon=10, n_obs_steps=2, n_action_steps=8)
    s = window_surprise(_states(x), windows, n_obs_steps=2, n_action_steps=8)
    assert s[0] == pytest.approx(0.08)  # padded: its two observations are the same first frame
    assert s[1] == pytest.approx(0.0)


def test_still_windows_have_no_keyframes():
    assert len(keyframe_rows(np.zeros(50), 0.9)) == 0
    assert len(keyframe_rows(np.zeros(0), 0.9)) == 0


def test_an_epoch_draws_each_keyframe_one_plus_repeat_times():
    rows = epoch_rows(10, np.array([2, 7]), repeat=3)
    counts = np.bincount(rows.numpy(), minlength=10)
    assert counts[2] == counts[7] == 4 and np.all(np.delete(counts, [2, 7]) == 1)
    assert epoch_rows(10, np.array([2, 7]), repeat=0) == 10
    assert epoch_rows(10, np.zeros(0, np.int64), repeat=3) == 10


def test_batches_without_keyframes_are_the_rows_they_were():
    # the batches of a run with keyframe_repeat 0 are a shuffle of range(n), as before the option
    for step in (0, 3, 17):
        perm = torch.randperm(100, generator=torch.Generator().manual_seed(5 * 1_000_003 + step // 6))
        assert torch.equal(_batch_rows(100, 16, seed=5, step=step), perm[(step % 6) * 16:(step % 6 + 1) * 16])
    rows = torch.tensor([0, 1, 2, 3, 3, 3])
    drawn = torch.cat([_batch_rows(rows, 2, seed=0, step=k) for k in range(3)])  # one epoch
    assert sorted(drawn.tolist()) == [0, 1, 2, 3, 3, 3]


def test_keyframe_params_are_validated_and_per_task():
    t = TrainParams(keyframe_repeat={"default": 0, "texture_sort": 4})
    assert t.keyframe_repeat_for("texture_sort") == 4 and t.keyframe_repeat_for("stack") == 0
    assert TrainParams(keyframe_repeat=2).keyframe_repeat_for("pour") == 2
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="keyframe_repeat.texture_sort: extra draws"):
            TrainParams(keyframe_repeat={"default": 0, "texture_sort": bad})
    with pytest.raises(ValueError, match="default"):
        TrainParams(keyframe_repeat={"texture_sort": 4})
    for bad in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match="keyframe_quantile"):
            TrainParams(keyframe_quantile=bad)


def test_keyframes_enter_only_their_own_tasks_run_hash(tmp_path):
    from ocra_policy.config import PolicyConfig
    from ocra_train.train import run_hash

    (tmp_path / "data.bin").write_bytes(b"x")
    on = TrainParams(keyframe_repeat={"default": 0, "texture_sort": 4})
    mine, other = PolicyConfig(task="texture_sort", tactile="scratch"), PolicyConfig(task="stack", tactile="none")
    assert run_hash(mine, on, tmp_path) != run_hash(mine, TrainParams(), tmp_path)
    assert run_hash(other, on, tmp_path) == run_hash(other, TrainParams(), tmp_path)
    # the quantile alone changes nothing where no task repeats keyframes
    assert run_hash(other, TrainParams(keyframe_quantile=0.5), tmp_path) == run_hash(other, TrainParams(), tmp_path)
