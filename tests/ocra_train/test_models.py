"""Encoders, fusion and the U-Net on tiny synthetic tensors: shapes and the ResFiLM identity."""

from __future__ import annotations

import torch

from ocra_policy.models.fusion import ConcatFusion, ResFiLMFusion, make_fusion
from ocra_policy.models.point_encoder import PointCloudEncoder
from ocra_policy.models.rgb_encoder import RGBEncoder, crop_images
from ocra_policy.models.tactile_encoder import TactileEncoder
from ocra_policy.models.unet1d import ConditionalUnet1D
from ocra_train.synthetic import tiny_vit_config

torch.set_num_threads(1)


def test_point_encoder_shape_order_and_count_invariance():
    torch.manual_seed(0)
    enc = PointCloudEncoder(in_channels=4, out_dim=32)
    pts = torch.randn(3, 50, 4)
    f = enc(pts)
    assert f.shape == (3, 32)
    perm = torch.randperm(50)
    assert torch.allclose(enc(pts[:, perm]), f, atol=1e-6)  # max-pool: order does not matter
    assert torch.allclose(enc(torch.cat([pts, pts[:, :7]], 1)), f, atol=1e-6)  # nor duplicates
    assert PointCloudEncoder(3, 16)(torch.randn(2, 10, 3)).shape == (2, 16)


def test_point_encoder_uses_the_label_channel():
    torch.manual_seed(0)
    enc = PointCloudEncoder(4, 16)
    pts = torch.randn(1, 20, 4)
    relabelled = pts.clone()
    relabelled[..., 3] = 2.0
    assert not torch.allclose(enc(pts), enc(relabelled))


def test_rgb_encoder_shape_and_crop():
    torch.manual_seed(0)
    enc = RGBEncoder(out_dim=24, width=4)
    img = torch.rand(2, 3, 32, 32)
    assert enc(img).shape == (2, 24)
    assert crop_images(img, 28, random=True).shape == (2, 3, 28, 28)
    centre = crop_images(img, 28, random=False)
    assert torch.equal(centre, img[:, :, 2:30, 2:30])


def test_rgb_encoder_at_full_width_is_the_recipes_resnet18_trunk():
    """width 64: torchvision's resnet18 without its pool and classifier has 11,176,512 weights
    (GroupNorm has BatchNorm's affine parameters); every norm is a GroupNorm of channels / 16."""
    enc = RGBEncoder(out_dim=64, width=64)
    trunk = sum(p.numel() for m in (enc.stem, enc.stages) for p in m.parameters())
    assert trunk == 11_176_512
    norms = [m for m in enc.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm | torch.nn.GroupNorm)]
    assert norms and all(isinstance(m, torch.nn.GroupNorm) and m.num_groups == m.num_channels // 16 for m in norms)
    assert isinstance(enc.head, torch.nn.Linear) and enc.pool.conv.out_channels == 32  # 32 keypoints -> linear
    assert enc(torch.rand(1, 3, 76, 76)).shape == (1, 64)


def test_rgb_policy_has_one_encoder_per_camera():
    from ocra_policy.config import PolicyConfig
    from ocra_policy.policy import DiffusionPolicy

    cfg = PolicyConfig(obs="rgb", tactile="none", cameras=("cam0", "cam1"), feature_dim=16, rgb_width=4,
                       unet_dims=(16, 32), horizon=8, n_action_steps=4)
    policy = DiffusionPolicy(cfg, normalizer=None)
    assert set(policy.rgb_encoders) == {"cam0", "cam1"}
    assert policy.rgb_encoders["cam0"] is not policy.rgb_encoders["cam1"]
    w0, w1 = (policy.rgb_encoders[c].stem[0].weight for c in ("cam0", "cam1"))
    assert not torch.equal(w0, w1)  # separately initialised


def test_tactile_encoder_both_pads():
    torch.manual_seed(0)
    enc = TactileEncoder(tiny_vit_config(), out_dim=16, n_pads=2, cell_mm=0.4, trainable=False)
    ff = torch.rand(3, 2, 3, 12, 16) * 0.01
    feats = enc.vit_features(ff)
    assert feats.shape == (3, enc.feature_dim) == (3, 2 * (32 + 3))  # ViT features + totals per pad
    torch.testing.assert_close(feats[:, -6:].reshape(3, 2, 3), ff.sum(dim=(-1, -2)))  # newtons
    assert enc(feats).shape == (3, 16)
    assert not any(p.requires_grad for p in enc.vit.parameters())
    enc.train()
    assert not enc.vit.training  # frozen encoder always runs in eval mode


def test_resfilm_is_identity_at_init_and_learns_alpha():
    torch.manual_seed(0)
    fuse = ResFiLMFusion(8)
    f_pc, f_t = torch.randn(4, 8), torch.randn(4, 8)
    out = fuse(f_pc, f_t)
    assert torch.equal(out, f_pc)  # alpha = 0: exactly the vision-only feature
    out.pow(2).sum().backward()
    assert fuse.alpha.grad is not None and fuse.alpha.grad.abs().item() > 0
    with torch.no_grad():
        fuse.alpha.fill_(0.5)
    assert not torch.allclose(fuse(f_pc, f_t), f_pc)


def test_concat_fusion():
    fuse = make_fusion("concat", 8)
    assert isinstance(fuse, ConcatFusion) and fuse.out_dim == 16
    a, b = torch.randn(2, 3, 8), torch.randn(2, 3, 8)
    out = fuse(a, b)
    assert out.shape == (2, 3, 16) and torch.equal(out[..., :8], a) and torch.equal(out[..., 8:], b)


def test_unet_shape_and_conditioning():
    torch.manual_seed(0)
    net = ConditionalUnet1D(action_dim=10, global_cond_dim=12, dims=(16, 32, 64), step_embed_dim=16)
    x = torch.randn(2, 16, 10)
    cond = torch.randn(2, 12)
    y = net(x, torch.tensor([3, 70]), cond)
    assert y.shape == x.shape
    assert net(x, 5, cond).shape == x.shape  # scalar timestep broadcasts
    assert not torch.allclose(net(x, 5, cond), net(x, 5, cond + 1))
