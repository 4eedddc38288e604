"""The dataset -> train -> export stages on a tiny synthetic task (explicit paths, no DVC)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from ocra_train.config import DatasetParams, ExportParams
from ocra_train.synthetic import tiny_policy_params, tiny_train_params, write_synthetic_artifacts, write_tiny_tactile_encoder
from stages import dataset as dataset_stage
from stages import export as export_stage
from stages import train as train_stage

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def chain(tmp_path_factory):
    root = tmp_path_factory.mktemp("stages")
    dirs = write_synthetic_artifacts(root, "toy", episodes=4, n_frames=16)
    ds = root / "data" / "dataset" / "toy.zarr"
    params = DatasetParams(image_size=32, n_points=64, n_scene_points=96)
    summary = dataset_stage.run("toy", dirs["raw"], dirs["clouds"], dirs["trajectories"], dirs["tactile_forces"], ds, params,
                              rotation="registered")
    enc = write_tiny_tactile_encoder(root / "tactile_encoder")
    train = tiny_train_params(steps=10, variants={"default": ["ours", "dp_rgb"]})
    metrics_file = root / "metrics" / "train" / "toy.json"
    results = train_stage.run("toy", ds, root / "models" / "toy" / "train", metrics_file, root / "plots" / "train" / "toy",
                              policy=tiny_policy_params(enc), train=train)
    return root, dirs, ds, params, summary, results, metrics_file


def test_dataset_stage_summary_and_cache(chain):
    root, dirs, ds, params, summary, *_ = chain
    summary = dict(summary)
    assert isinstance(summary.pop("replaced_steps"), int)
    assert summary == {"episodes": 4, "episodes_train": 3, "episodes_val": 1, "frames": 64, "has_tactile": True}
    mtime = (ds / "zarr.json").stat().st_mtime_ns
    again = dataset_stage.run("toy", dirs["raw"], dirs["clouds"], dirs["trajectories"], dirs["tactile_forces"], ds, params,
                              rotation="registered")
    assert {k: v for k, v in again.items() if k != "replaced_steps"} == summary and (ds / "zarr.json").stat().st_mtime_ns == mtime  # unchanged inputs: kept


def test_train_stage_metrics_per_variant(chain):
    root, *_, results, metrics_file = chain
    saved = json.loads(metrics_file.read_text())
    assert set(saved) == {"ours", "dp_rgb"} == set(results)
    for m in saved.values():
        for k in ("action_trans_err_mm", "action_rot_err_deg", "action_force_err_n", "train_wall_s"):
            assert isinstance(m[k], float) and np.isfinite(m[k]) and m[k] >= 0, k
    plots = root / "plots" / "train" / "toy"
    assert (plots / "loss.png").is_file() and (plots / "ours.csv").is_file() and (plots / "dp_rgb.csv").is_file()


def test_export_stage_freezes_every_variant(chain):
    from ocra_train import load_policy

    root, *_ = chain
    frozen = root / "models" / "toy" / "frozen"
    paths = export_stage.run("toy", root / "models" / "toy" / "train", frozen, ExportParams(), variants=["ours", "dp_rgb"])
    assert sorted(p.name for p in paths) == ["dp_rgb", "ours"]
    ours = load_policy(frozen / "ours")
    assert ours.config.obs == "object_cloud" and ours.config.tactile == "pretrained"
    assert load_policy(frozen / "dp_rgb").config.obs == "rgb"
    with pytest.raises(FileNotFoundError, match="not trained"):
        export_stage.run("toy", root / "models" / "toy" / "train", root / "x", ExportParams(), variants=["ours_wo_fusion"])


def test_variants_start_costliest_first_and_report_in_the_params_order(chain):
    *_, results, _ = chain
    assert list(results) == ["ours", "dp_rgb"]  # the metrics keep the params' order
    from ocra_policy.config import VARIANTS
    from pipeline.config import load_section

    root, _, ds, *_ = chain
    assert train_stage.dataset_frames(ds) == 64
    policy = load_section("policy")
    train = tiny_train_params(steps=1000, variants={"default": list(VARIANTS)})
    order = train_stage.longest_first(list(VARIANTS), policy, train, "toy", frames=1080)
    assert sorted(order) == sorted(VARIANTS)
    assert order[0] == "dp_rgb" and order[-1] in ("dp_wo_oc", "ours_wo_tactile")
    # a tie keeps the params' order: Ours computes the ViT features that Ours w/o fusion then reads
    assert order.index("ours") < order.index("ours_wo_pretrain") < order.index("ours_wo_fusion")
    # a dataset large enough makes the ViT's pass the costlier part
    assert train_stage.longest_first(["dp_rgb", "ours"], policy, train, "toy", frames=10_000)[0] == "ours"
