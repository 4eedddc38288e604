"""The pads' imprint spreads beside their force totals (policy.tactile_imprint;
ocra_policy/models/tactile_encoder.py pad_summary)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from ocra_policy.config import PolicyConfig, PolicyParams
from ocra_policy.models.tactile_encoder import TactileEncoder, pad_summary
from ocra_policy.models.tactile_vit import TactileViTConfig


def _band(width: int, hw=(30, 40), load=0.1) -> torch.Tensor:
    """Two pads, each pressed by a band `width` rows wide, centred, over every column."""
    f = torch.zeros(1, 2, 3, *hw)
    top = (hw[0] - width) // 2
    f[:, :, 0, top:top + width, :] = load
    f[:, :, 1] = 0.02  # shear: not part of the spread
    return f


def test_without_the_imprint_the_summary_is_the_totals_as_before():
    f = torch.rand(4, 2, 3, 30, 40)
    assert torch.equal(pad_summary(f, 0.8), f.float().sum(dim=(-1, -2)))


def test_the_spread_is_the_bands_standard_deviation_in_mm():
    s = pad_summary(_band(20), cell_mm=0.8, imprint=True)
    assert s.shape == (1, 2, 5)
    rows_mm = 0.8 * np.arange(20)
    assert s[0, 0, 3].item() == pytest.approx(rows_mm.std(), rel=1e-4)  # over the rows: the band
    assert s[0, 0, 4].item() == pytest.approx((0.8 * np.arange(40)).std(), rel=1e-4)  # over the columns: all
    assert torch.equal(s[..., :3], _band(20).sum(dim=(-1, -2)))


def test_a_wider_flat_spreads_wider_and_the_load_does_not_matter():
    # the hexagon's 17.3 mm flat against the octagon's 12.4 mm, at 0.8 mm a cell
    hexagon, octagon = pad_summary(_band(22), 0.8, True), pad_summary(_band(16), 0.8, True)
    assert hexagon[0, 0, 3] > octagon[0, 0, 3] + 1.0
    pressed = pad_summary(_band(22, load=0.5), 0.8, True)
    torch.testing.assert_close(pressed[..., 3:], hexagon[..., 3:])


def test_no_contact_gives_no_spread_and_tension_is_not_load():
    assert pad_summary(torch.zeros(1, 2, 3, 30, 40), 0.8, True)[..., 3:].abs().max() < 1e-5
    f = _band(10)
    f[:, :, 0, :2] = -1.0  # a negative normal reading (noise of the force model) pulls nothing
    torch.testing.assert_close(pad_summary(f, 0.8, True)[..., 3:], pad_summary(_band(10), 0.8, True)[..., 3:])


def test_the_encoder_takes_five_values_a_pad_with_the_imprint():
    cfg = TactileViTConfig(image_size=16, patch_size=8, embed_dim=16, depth=1, num_heads=2)
    plain, imprint = TactileEncoder(cfg, out_dim=8), TactileEncoder(cfg, out_dim=8, imprint=True)
    assert (plain.feature_dim, imprint.feature_dim) == (2 * (16 + 3), 2 * (16 + 5))
    features = imprint.vit_features(_band(20, hw=(12, 20)))
    assert features.shape == (1, imprint.feature_dim)
    assert imprint(features).shape == (1, 8)


def test_the_imprint_is_per_task_and_written_only_when_on():
    params = PolicyParams(tactile_imprint={"default": False, "texture_sort": True})
    assert params.checkpoint_config("texture_sort", "ours").tactile_imprint is True
    assert params.checkpoint_config("stack", "ours").tactile_imprint is False
    without_touch = dataclasses.replace(params, tactile="none")  # ours_wo_tactile's override
    assert without_touch.checkpoint_config("texture_sort", "ours_wo_tactile").tactile_imprint is False
    # off: the config (and with it a run's hash and config.json bytes) is as before the option
    assert "tactile_imprint" not in PolicyConfig().to_dict()
    on = PolicyConfig(tactile_imprint=True)
    assert PolicyConfig.from_dict(on.to_dict()) == on
    for bad in ({"texture_sort": True}, {"default": "yes"}):
        with pytest.raises(ValueError, match="tactile_imprint"):
            PolicyParams(tactile_imprint=bad)
