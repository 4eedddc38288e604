"""The policy's one config: params.yaml's `policy` section and config.json are the same dataclass."""

import dataclasses
import json

import pytest

from ocra_policy.config import CONFIG_NAME, VARIANTS, PolicyConfig, PolicyParams, variant_policy
from pipeline.config import ParamsError, load_section
from ocra_policy.observation import ACTION, POINT_CLOUD, STATE, TACTILE, image_key


def test_params_view_and_checkpoint_share_every_field():
    config_fields = [f.name for f in dataclasses.fields(PolicyConfig)]
    params_fields = [f.name for f in dataclasses.fields(PolicyParams)]
    assert params_fields == config_fields + ["tactile_encoder"]  # one definition, one extra choice


def test_checkpoint_config_round_trips_through_config_json(tmp_path):
    params = variant_policy(PolicyParams(n_action_steps={"default": 8, "weight_sort": 4}), "dp_rgb")
    cfg = params.checkpoint_config("weight_sort", "dp_rgb", action_mode="relative", cameras=("cam0", "cam1"),
                                   image_size=84, n_pads=2, tactile_cell_mm=0.4)
    assert cfg.n_action_steps == 4 and cfg.obs == "rgb" and cfg.tactile == "none" and cfg.task == "weight_sort"
    cfg.save(tmp_path)
    stored = json.loads((tmp_path / CONFIG_NAME).read_text())
    assert "tactile_encoder" not in stored and stored["n_action_steps"] == 4
    assert PolicyConfig.load(tmp_path) == cfg
    with pytest.raises(TypeError, match="unknown field"):
        params.checkpoint_config("stack", "ours", no_such_field=1)


def test_fields_set_by_training_are_refused_in_params_yaml(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("policy:\n  cameras: [cam9]\n")
    with pytest.raises(ParamsError, match="cameras is set by training"):
        load_section("policy", path)
    path.write_text("policy:\n  no_such_key: 1\n")
    with pytest.raises(ParamsError, match="no_such_key"):
        load_section("policy", path)


def test_features_declare_the_inputs_and_the_action():
    cfg = PolicyConfig(tactile="pretrained", n_pads=2)
    assert list(cfg.input_features) == [POINT_CLOUD, TACTILE, STATE]
    assert cfg.input_features[STATE] == (9,) and cfg.input_features[TACTILE][:2] == (2, 3)
    rgb = PolicyConfig(obs="rgb", tactile="none", cameras=("cam0", "cam1"), image_size=84)
    assert rgb.input_features[image_key("cam1")] == (84, 84, 3)
    assert cfg.output_features == {ACTION: (cfg.horizon, cfg.action_dim)}


def test_every_variant_is_an_override_of_known_fields():
    names = {f.name for f in dataclasses.fields(PolicyParams)}
    for overrides in VARIANTS.values():
        assert set(overrides) <= names


def test_the_tactile_pooling_and_dropout_are_checked():
    assert PolicyConfig(tactile_pooling="grid4", tactile_dropout=0.5).tactile_pooling == "grid4"
    with pytest.raises(ValueError, match="tactile_pooling='max'"):
        PolicyConfig(tactile_pooling="max")
    with pytest.raises(ValueError, match="tactile_dropout"):
        PolicyConfig(tactile_dropout=1.0)
