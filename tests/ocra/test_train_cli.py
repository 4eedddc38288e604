"""`ocra train run --set/--out`: side experiments never write over the pipeline's outputs."""

import pytest
import typer
from typer.testing import CliRunner

from ocra.commands import train as train_cmd


def test_overrides_group_by_section_and_parse_yaml_values():
    got = train_cmd._overrides(["policy.rgb_width=16", "train.steps=300", "policy.unet_dims=[16, 32]"])
    assert got == {"policy": {"policy.rgb_width": 16, "policy.unet_dims": [16, 32]}, "train": {"train.steps": 300}}


@pytest.mark.parametrize("bad", ["rgb_width=16", "policy.rgb_width", "depth.backend=sensor"])
def test_overrides_reject_keys_outside_policy_and_train(bad):
    with pytest.raises(typer.BadParameter, match="policy. or train."):
        train_cmd._overrides([bad])


def test_set_without_out_is_refused_before_any_training(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no dataset here: a run that started would fail differently
    result = CliRunner().invoke(train_cmd.app, ["run", "stack", "--set", "policy.rgb_width=16"])
    assert result.exit_code != 0
    assert "--out" in result.output
