"""Normaliser: round trip, ranges, flat features, identity channels, safetensors save/load."""

from __future__ import annotations

import numpy as np
import torch

from ocra_policy.normalize import Normalizer, compute_stats


def _norm():
    rng = np.random.default_rng(0)
    a = rng.normal(3.0, 2.0, (200, 4)).astype(np.float32)
    a[:, 2] = 7.0  # a constant feature
    b = rng.uniform(-5, 5, (200, 50, 4)).astype(np.float32)
    stats = {"a": compute_stats(a), "b": compute_stats(b)}
    return Normalizer.from_stats(stats, {"a": "min_max", "b": "mean_std"}, identity_features={"b": [3]}), a, b


def test_min_max_maps_train_range_to_unit_interval_and_round_trips():
    n, a, _ = _norm()
    x = torch.from_numpy(a)
    y = n.normalize("a", x)
    varying = [0, 1, 3]
    assert torch.allclose(y[:, varying].min(0).values, torch.full((3,), -1.0), atol=1e-5)
    assert torch.allclose(y[:, varying].max(0).values, torch.full((3,), 1.0), atol=1e-5)
    assert torch.allclose(y[:, 2], torch.zeros(200))  # flat feature is only centred, not blown up
    assert torch.allclose(n.unnormalize("a", y), x, atol=1e-5)


def test_mean_std_and_identity_channel():
    n, _, b = _norm()
    x = torch.from_numpy(b)
    y = n.normalize("b", x)
    assert torch.allclose(y[..., :3].reshape(-1, 3).mean(0), torch.zeros(3), atol=1e-4)
    assert torch.allclose(y[..., :3].reshape(-1, 3).std(0), torch.ones(3), atol=1e-2)
    assert torch.equal(y[..., 3], x[..., 3])  # e.g. a point cloud's label stays as is
    assert torch.allclose(n.unnormalize("b", y), x, atol=1e-4)


def test_save_load_round_trip(tmp_path):
    n, a, _ = _norm()
    path = n.save(tmp_path / "normalizer.safetensors")
    m = Normalizer.load(path)
    assert m.modes == n.modes
    x = torch.from_numpy(a)
    assert torch.equal(m.normalize("a", x), n.normalize("a", x))
    assert "b" in m and "c" not in m


def test_pinned_constant_outputs_come_back_exactly():
    a = np.zeros((10, 2), np.float32)
    a[:, 0] = np.linspace(-1, 1, 10)
    a[:, 1] = 0.25  # e.g. the z part of a yaw-only 6D rotation
    stats = {"action": compute_stats(a)}
    free = Normalizer.from_stats(stats, {"action": "min_max"})
    pinned = Normalizer.from_stats(stats, {"action": "min_max"}, pinned=["action"])
    noisy_output = torch.tensor([[0.1, 0.7]])  # a denoiser's residual error in normalised units
    assert abs(free.unnormalize("action", noisy_output)[0, 1] - 0.25) > 0.5
    assert abs(pinned.unnormalize("action", noisy_output)[0, 1] - 0.25) < 1e-4
    x = torch.from_numpy(a)
    assert torch.allclose(pinned.normalize("action", x)[:, 1], torch.zeros(10))
    assert torch.allclose(pinned.unnormalize("action", pinned.normalize("action", x)), x, atol=1e-6)
