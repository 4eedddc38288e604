"""A task's own perception params (tasks.<task>.params): dotted keys of a perception section,
applied to that task's stages and its online perception only, and validated with a clear error."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from pipeline.config import ParamsError

ROOT = Path(__file__).resolve().parents[2]


def _params(tmp_path: Path, **sweep_extra) -> Path:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["tasks"]["sweep"] = {**params["tasks"]["sweep"], **sweep_extra}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def test_a_tasks_params_set_its_section_and_no_other_tasks(tmp_path):
    from pipeline.tasks import task_section, task_spec

    path = _params(tmp_path, params={"clouds.mask_erode_px": 0, "trajectories.max_iterations": 30})
    shared = yaml.safe_load(path.read_text())["clouds"]["mask_erode_px"]
    assert shared != 0  # else this test shows nothing
    assert task_section("clouds", "sweep", path).mask_erode_px == 0
    assert task_section("trajectories", "sweep", path).max_iterations == 30
    assert task_section("clouds", "stack", path).mask_erode_px == shared
    assert task_section("depth", "sweep", path) == task_section("depth", "stack", path)
    assert task_spec("sweep", path).overrides("clouds") == {"clouds.mask_erode_px": 0}


@pytest.mark.parametrize("key, why", [("simulate.fps", "not a dotted key of a perception section"),
                                      ("mask_erode_px", "not a dotted key of a perception section")])
def test_a_key_outside_perception_is_refused_naming_it(tmp_path, key, why):
    from pipeline.tasks import task_spec

    with pytest.raises(ParamsError, match=f"tasks.sweep.*{key}.*{why}"):
        task_spec("sweep", _params(tmp_path, params={key: 1}))


def test_an_unknown_or_bad_value_fails_when_the_section_is_read(tmp_path):
    from pipeline.tasks import task_section

    with pytest.raises(ParamsError, match="unknown key.*mask_erode"):
        task_section("clouds", "sweep", _params(tmp_path, params={"clouds.mask_erode": 0}))


def test_the_simulation_key_ignores_a_tasks_perception_params(tmp_path, monkeypatch):
    """Perception overrides do not re-simulate: the simulate stage's key leaves them out."""
    from stages.simulate import simulation_key

    monkeypatch.chdir(ROOT)  # the key reads dvc.yaml's deps for the code fingerprint
    monkeypatch.setenv("OCRA_PARAMS", str(_params(tmp_path)))
    before = simulation_key("sweep")
    monkeypatch.setenv("OCRA_PARAMS", str(_params(tmp_path, params={"clouds.mask_erode_px": 3})))
    assert simulation_key("sweep") == before
    monkeypatch.setenv("OCRA_PARAMS", str(_params(tmp_path, seed=7)))
    assert simulation_key("sweep") != before
