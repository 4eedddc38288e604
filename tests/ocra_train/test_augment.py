import numpy as np
import pytest
import torch

from ocra_train.augment import mirror_x
from ocra_train.config import TrainParams
from ocra_train.observation import ACTION, POINT_CLOUD, STATE, TACTILE_FEATURES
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
    }
    out = mirror_x(batch, torch.tensor([True]))
    np.testing.assert_allclose(out[STATE][0].numpy(), pose_to_state(reflected), atol=1e-12)
    np.testing.assert_allclose(out[ACTION][0].numpy(), actions_from_poses(reflected, force), atol=1e-12)
    np.testing.assert_allclose(out[POINT_CLOUD][0, :, 0].numpy(), -pts[:, 0])
    np.testing.assert_array_equal(out[POINT_CLOUD][0, :, 3].numpy(), pts[:, 3])  # labels kept
    assert out[TACTILE_FEATURES] is batch[TACTILE_FEATURES]  # touch as recorded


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


def test_mirror_fraction_per_variant_and_in_the_run_hash(tmp_path):
    from ocra_train.configuration import PolicyConfig
    from ocra_train.train import mirror_fraction, run_hash

    (tmp_path / "data.bin").write_bytes(b"x")
    on = TrainParams(mirror_x={"default": 0.0, "stack": 0.5})
    cloud, rgb = PolicyConfig(task="stack", tactile="none"), PolicyConfig(task="stack", tactile="none", obs="rgb")
    assert mirror_fraction(cloud, on) == 0.5 and mirror_fraction(rgb, on) == 0.0  # a flipped view is no camera's
    assert run_hash(cloud, on, tmp_path) != run_hash(cloud, TrainParams(), tmp_path)
    assert run_hash(rgb, on, tmp_path) == run_hash(rgb, TrainParams(), tmp_path)  # unmirrored: same run
