"""The ViT tactile encoder: input preprocessing, shapes, MAE masking, checkpoints, resumable pretraining."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import dataclasses  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import torch  # noqa: E402

from ocra_policy.models.tactile_vit import TactileViT, TactileViTConfig, tactile_input  # noqa: E402

torch.set_num_threads(1)
TINY = TactileViTConfig(embed_dim=32, depth=2, num_heads=2, decoder_dim=16, decoder_depth=1, decoder_heads=2)


def test_default_config_is_vit_tiny_with_64_tokens():
    c = TactileViTConfig()
    assert (c.embed_dim, c.depth, c.num_patches, c.mask_ratio) == (192, 12, 64, 0.75)
    assert 5.0e6 < TactileViT(c).num_parameters() < 6.0e6
    with pytest.raises(ValueError):
        TactileViTConfig(image_size=60, patch_size=8)


def test_tactile_input_units_and_kinds():
    ff = np.zeros((3, 30, 40), np.float32)
    ff[0] = 20e3 * 0.64e-6  # 20 kPa on 0.8 mm cells (N per cell)
    x = tactile_input(ff, cell_mm=0.8)
    assert x.shape == (1, 3, 64, 64) and x.dtype == torch.float32
    assert float(x[0, 0].mean()) == pytest.approx(1.0, rel=1e-4) and float(x[0, 1:].abs().max()) == 0.0
    assert tactile_input(np.zeros((5, 3, 30, 40)), cell_mm=0.8).shape == (5, 3, 64, 64)
    flow = np.zeros((240, 320, 2), np.float32)
    flow[..., 0] = 5.0
    xf = tactile_input(flow, kind="flow")
    assert xf.shape == (1, 3, 64, 64) and float(xf[0, 0].mean()) == pytest.approx(1.0)
    fr = np.full((240, 320), 100, np.uint8)
    xr = tactile_input(fr, kind="frames", reference=fr)
    assert xr.shape == (1, 3, 64, 64) and float(xr[0, 2].abs().max()) == 0.0
    with pytest.raises(ValueError):
        tactile_input(fr, kind="frames")
    with pytest.raises(ValueError):
        tactile_input(np.zeros((2, 30, 40)))


def test_forward_tokens_mae_and_checkpoint_roundtrip(tmp_path):
    torch.manual_seed(0)
    m = TactileViT(TINY)
    x = torch.randn(4, 3, 64, 64)
    assert m(x).shape == (4, 32) and m.tokens(x).shape == (4, 64, 32)
    loss, pred, mask = m.mae_loss(x, generator=torch.Generator().manual_seed(0))
    assert torch.isfinite(loss) and pred.shape == (4, 64, 8 * 8 * 3)
    assert (mask.sum(1) == 48).all()  # 75 % of the 64 patches are masked
    m.save_pretrained(tmp_path / "enc")
    assert sorted(p.name for p in (tmp_path / "enc").iterdir()) == ["config.json", "model.safetensors"]
    m2 = TactileViT.from_pretrained(tmp_path / "enc")
    assert m2.config == TINY
    torch.testing.assert_close(m2(x), m(x))
    enc = TactileViT.from_pretrained(tmp_path / "enc", encoder_only=True)
    torch.testing.assert_close(enc(x), m(x))
    with pytest.raises(FileNotFoundError):
        TactileViT.from_pretrained(tmp_path / "nothing")
    with pytest.raises(ValueError):
        m(torch.randn(1, 3, 32, 32))


def _tiny_corpus(path, n=96):
    from pipeline.store import write_zarr

    rng = np.random.default_rng(0)
    labels = rng.integers(0, 2, n)
    ff = np.zeros((n, 3, 30, 40), np.float16)
    for i, lab in enumerate(labels):  # class 0: narrow band, class 1: wide band
        w = 4 if lab == 0 else 12
        ff[i, 0, 15 - w // 2 : 15 + w // 2] = rng.uniform(0.005, 0.02)
    write_zarr(path, {"pretrain_force_field": ff, "pretrain_label": labels.astype(np.int8),
                      "pretrain_totals": ff.astype(np.float32).sum(axis=(2, 3))},
               attrs={"classes": ["hex", "oct"], "cell_mm": 0.8}, frame_axes={"pretrain_force_field": 1})
    return path


def test_pretraining_is_deterministic_and_resumes_exactly(tmp_path):
    from ocra_train.tactile_pretrain import pretrain, probe_report
    from pipeline.tactile.config import TactilePretrainParams

    corpus = _tiny_corpus(tmp_path / "corpus.zarr")
    p = TactilePretrainParams(images=48, batch_size=8, embed_dim=32, depth=2, num_heads=2, decoder_dim=16,
                              decoder_depth=1, probe_train=24, probe_test=16, checkpoint_every=2, threads=1)
    full, stats = pretrain(p, corpus)
    assert stats["steps"] == 6 and stats["images_per_s"] > 0
    part, _ = pretrain(p, corpus, tmp_path / "ckpt", key="k", stop_after=3)
    resumed, _ = pretrain(p, corpus, tmp_path / "ckpt", key="k")
    for a, b in zip(full.state_dict().values(), resumed.state_dict().values()):
        torch.testing.assert_close(a, b)
    # resumed from the finished checkpoint: no step left to take, the steps' throughput still reported
    _, finished = pretrain(p, corpus, tmp_path / "ckpt", key="k")
    assert finished["images_per_s"] is not None and finished["images_per_s"] > 0
    other, _ = pretrain(dataclasses.replace(p, seed=1), corpus)
    assert not torch.equal(other.patch_embed.weight, full.patch_embed.weight)
    rep = probe_report(full, p, corpus)
    for k in ("probe_accuracy_pretrained", "probe_accuracy_scratch", "probe_hexoct_accuracy_pretrained",
              "probe_accuracy_grid4_pretrained", "probe_hexoct_accuracy_grid4_scratch"):
        assert 0.0 <= rep[k] <= 1.0
    assert rep["probe_accuracy_scratch"] > 0.7  # the two band widths are linearly separable


def test_grid4_pooling_keeps_where_on_the_pad_a_token_is():
    from ocra_policy.models.tactile_vit import pool_tokens

    # 8 x 8 tokens (row-major, as TactileViT.tokens orders patches), channel 0 = column, 1 = row
    rows, cols = torch.meshgrid(torch.arange(8.0), torch.arange(8.0), indexing="ij")
    tokens = torch.stack([cols.flatten(), rows.flatten()], dim=1)[None]  # (1, 64, 2)
    mean = pool_tokens(tokens, "mean")
    assert mean.shape == (1, 2) and torch.allclose(mean, torch.tensor([[3.5, 3.5]]))
    grid = pool_tokens(tokens, "grid4").reshape(2, 4, 4)  # (D, 4, 4): each cell averages 2 x 2 tokens
    assert torch.allclose(grid[0, 2], torch.tensor([0.5, 2.5, 4.5, 6.5]))  # columns vary along a row
    assert torch.allclose(grid[1, :, 3], torch.tensor([0.5, 2.5, 4.5, 6.5]))  # rows vary down a column
    with pytest.raises(ValueError, match="square token grid"):
        pool_tokens(torch.zeros(1, 10, 2), "grid4")
    with pytest.raises(ValueError, match="unknown token pooling"):
        pool_tokens(tokens, "cls")


def test_the_policy_s_tactile_encoder_pools_its_tokens_as_configured():
    from ocra_policy.models.tactile_encoder import TactileEncoder

    cfg = TactileViTConfig(image_size=32, patch_size=8, embed_dim=16, depth=1, num_heads=2)
    fields = torch.rand(3, 2, 3, 20, 20)
    mean = TactileEncoder(cfg, out_dim=8, pooling="mean")
    grid = TactileEncoder(cfg, out_dim=8, pooling="grid4")
    grid.vit.load_state_dict(mean.vit.state_dict())
    assert (mean.feature_dim, grid.feature_dim) == (2 * (16 + 3), 2 * (16 * 16 + 3))
    fm, fg = mean.vit_features(fields), grid.vit_features(fields)
    assert fm.shape == (3, mean.feature_dim) and fg.shape == (3, grid.feature_dim)
    # the grid's cells average to the mean of the tokens (each of the 16 cells holds 1 token here)
    cells = fg[:, : 16 * 16].reshape(3, 16, 16).mean(-1)
    torch.testing.assert_close(cells, fm[:, :16], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(fg[:, -6:], fm[:, -6:])  # the pads' totals, the same
    assert grid(fg).shape == (3, 8)
    with pytest.raises(ValueError, match="unknown token pooling"):
        TactileEncoder(cfg, out_dim=8, pooling="cls")


def test_the_tactile_feature_dropout_acts_in_training_only():
    from ocra_policy.models.tactile_encoder import TactileEncoder

    cfg = TactileViTConfig(image_size=16, patch_size=8, embed_dim=16, depth=1, num_heads=2)
    plain, dropped = TactileEncoder(cfg, out_dim=8), TactileEncoder(cfg, out_dim=8, dropout=0.5)
    dropped.load_state_dict(plain.state_dict())  # no weights of its own: checkpoints load as before
    features = plain.vit_features(torch.rand(4, 2, 3, 12, 12))
    plain.eval(), dropped.eval()
    torch.testing.assert_close(dropped(features), plain(features))
    dropped.train()
    assert not torch.allclose(dropped(features), plain(features))
