"""params.yaml validation: clear errors naming the dotted key."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import pytest

from pipeline.config import ParamsError, apply_overrides, from_dict, read_params, validate_all


@dataclass(frozen=True)
class Inner:
    fovy: float = 45.0


@dataclass(frozen=True)
class Section:
    backend: Literal["a", "b"] = "a"
    n: int = 3
    sizes: tuple[int, int] = (1, 2)
    cams: dict[str, Inner] = field(default_factory=dict)
    path: str | None = None


def test_defaults_and_values():
    s = from_dict(Section, {"backend": "b", "n": 5, "cams": {"c0": {"fovy": 60}}}, "x")
    assert s.backend == "b" and s.n == 5 and s.cams["c0"].fovy == 60.0 and s.sizes == (1, 2)


@pytest.mark.parametrize(
    "data, needle",
    [
        ({"backend": "c"}, "x.backend: 'c' is not one of a | b"),
        ({"n": "3"}, "x.n: expected an integer"),
        ({"n": True}, "x.n: expected an integer"),
        ({"bogus": 1}, "unknown key(s) bogus"),
        ({"sizes": [1]}, "x.sizes: expected 2 values"),
        ({"cams": {"c0": {"fovy": "wide"}}}, "x.cams.c0.fovy: expected a number"),
    ],
)
def test_errors_name_the_key(data, needle):
    with pytest.raises(ParamsError) as e:
        from_dict(Section, data, "x")
    assert needle in str(e.value)


def test_overrides_set_dotted_keys():
    out = apply_overrides({"depth": {"backend": "stereo"}}, {"depth.backend": "sensor", "depth.vggt.checkpoint": "m"})
    assert out == {"depth": {"backend": "sensor", "vggt": {"checkpoint": "m"}}}


def test_repository_params_yaml_is_valid():
    root = Path(__file__).resolve().parents[2]
    validate_all(root / "params.yaml")


def test_unknown_section_is_reported(tmp_path: Path):
    p = tmp_path / "params.yaml"
    p.write_text("tasks: {stack: {source: sim}}\ndepht: {backend: sensor}\n")
    with pytest.raises(ParamsError, match="unknown section.*depht"):
        validate_all(p)


def test_read_params_sees_an_edit_and_hands_out_copies(tmp_path: Path):
    p = tmp_path / "params.yaml"
    p.write_text("depth: {backend: sensor}\n")
    first = read_params(p)
    first["depth"]["backend"] = "changed by a caller"
    assert read_params(p) == {"depth": {"backend": "sensor"}}  # a caller's edit stays its own
    p.write_text("depth: {backend: stereo}\n")  # the same file with new text
    assert read_params(p) == {"depth": {"backend": "stereo"}}


def test_read_params_names_a_broken_file(tmp_path: Path):
    p = tmp_path / "params.yaml"
    p.write_text("depth: {backend: [\n")
    with pytest.raises(ParamsError, match="params.yaml: not valid YAML"):
        read_params(p)
    p.write_text("- a\n- b\n")
    with pytest.raises(ParamsError, match="expected a mapping of sections"):
        read_params(p)
