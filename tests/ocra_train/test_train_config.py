"""The dataset / policy / train / export sections of params.yaml and the variant table."""

from __future__ import annotations

import pytest

from ocra_policy.config import VARIANTS, PolicyParams, variant_policy
from ocra_train.config import TrainParams
from pipeline.config import ParamsError, load_section


def test_defaults_are_the_full_method():
    p = PolicyParams()
    assert (p.obs, p.tactile, p.fusion, p.n_obs_steps) == ("object_cloud", "pretrained", "resfilm", 2)
    assert p.action_steps_for("weight_sort") == 4 and p.action_steps_for("stack") == 8
    assert (p.num_train_timesteps, p.num_inference_steps, p.beta_schedule) == (100, 10, "squaredcos_cap_v2")


def test_variants_change_only_what_the_paper_changes():
    p = PolicyParams(feature_dim=32)
    expect = {
        "ours": ("object_cloud", "pretrained", "resfilm"),
        "dp_rgb": ("rgb", "none", "resfilm"),
        "dp_wo_oc": ("scene_cloud", "none", "resfilm"),
        "ours_wo_tactile": ("object_cloud", "none", "resfilm"),
        "ours_wo_pretrain": ("object_cloud", "scratch", "resfilm"),
        "ours_wo_fusion": ("object_cloud", "pretrained", "concat"),
    }
    assert set(expect) == set(VARIANTS)
    for name, triple in expect.items():
        v = variant_policy(p, name)
        assert (v.obs, v.tactile, v.fusion) == triple and v.feature_dim == 32
    with pytest.raises(ParamsError, match="unknown policy variant"):
        variant_policy(p, "ours_v2")


def test_train_variants_per_task():
    t = TrainParams()
    assert t.variants_for("stack") == ["ours", "dp_rgb", "dp_wo_oc"]
    assert t.variants_for("weight_sort") == ["ours", "ours_wo_tactile"]
    assert t.variants_for("other") == ["ours"]
    with pytest.raises(ValueError, match="unknown"):
        TrainParams(variants={"default": ["nope"]})


def test_sections_load_from_params_yaml(tmp_path):
    f = tmp_path / "params.yaml"
    f.write_text(
        "policy: {obs: scene_cloud, n_action_steps: {default: 4}}\n"
        "train: {steps: 10, variants: {default: [ours, dp_rgb]}}\n"
        "dataset: {action: absolute}\nexport: {use_ema: false}\n"
    )
    assert load_section("policy", f).obs == "scene_cloud"
    assert load_section("train", f).variants_for("x") == ["ours", "dp_rgb"]
    assert load_section("dataset", f).action == "absolute"
    assert load_section("export", f).use_ema is False
    assert load_section("policy", f, overrides={"policy.tactile": "none"}).tactile == "none"
    f.write_text("policy: {obs: depth}\n")
    with pytest.raises(ParamsError, match="policy.obs"):
        load_section("policy", f)
    f.write_text("policy: {horizon: 6, n_action_steps: {default: 4}}\n")  # two downsamplings need 4k
    with pytest.raises(ParamsError, match="multiple of 4"):
        load_section("policy", f)


def test_train_steps_per_task_and_in_the_run_hash(tmp_path):
    """`steps` is one count, or one per task name ("default" for the others); a run's hash holds
    its own task's count, so giving one task more steps leaves the others' runs as they were."""
    from ocra_policy.config import PolicyConfig
    from ocra_train.train import run_hash

    assert TrainParams(steps=500).steps_for("pour") == 500
    more = TrainParams(steps={"default": 1000, "pour": 3000})
    assert (more.steps_for("pour"), more.steps_for("stack")) == (3000, 1000)
    (tmp_path / "data.bin").write_bytes(b"x")
    stack, pour = PolicyConfig(task="stack", tactile="none"), PolicyConfig(task="pour", tactile="none")
    assert run_hash(stack, more, tmp_path) == run_hash(stack, TrainParams(), tmp_path)
    assert run_hash(pour, more, tmp_path) != run_hash(pour, TrainParams(), tmp_path)
    assert run_hash(pour, more, tmp_path) == run_hash(pour, TrainParams(steps=3000), tmp_path)
    for bad, why in (({"pour": 3000}, "default"), ({"default": 1000, "pour": 0}, "positive"), (0, "positive")):
        with pytest.raises(ValueError, match=why):
            TrainParams(steps=bad)
