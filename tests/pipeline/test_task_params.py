"""A task's own params (tasks.<task>.params): dotted keys of a perception section or the
dataset's, applied to that task's stages and its online perception only, and validated with a
clear error."""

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


def test_a_tasks_dataset_params_set_its_label_cleaning_only(tmp_path):
    """A turning tool's labels (Pour: the registered track uncleaned) without touching another
    task's dataset."""
    from pipeline.tasks import task_section

    path = _params(tmp_path, params={"dataset.smooth_steps": 1, "dataset.anchor_window": 0})
    mine, other = task_section("dataset", "sweep", path), task_section("dataset", "stack", path)
    assert (mine.smooth_steps, mine.anchor_window) == (1, 0)
    assert (other.smooth_steps, other.anchor_window) != (1, 0)
    assert mine.n_points == other.n_points


def test_a_task_can_have_its_own_rig_and_the_others_keep_the_shared_one(tmp_path):
    from pipeline.tasks import task_section

    path = _params(tmp_path, params={"simulate.rig": "converging", "simulate.randomise.lights": True})
    mine, other = task_section("simulate", "sweep", path), task_section("simulate", "stack", path)
    assert mine.rig == "converging" and mine.randomise.lights and not mine.randomise.rig
    assert other.rig in (None, "parallel") and not other.randomise.any and other.cameras != mine.cameras


@pytest.mark.parametrize("key, why", [("tactile_sensor.enabled", "not a dotted key of a section a task may set"),
                                      ("train.steps", "not a dotted key of a section a task may set"),
                                      ("mask_erode_px", "not a dotted key of a section a task may set")])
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


def test_the_simulation_key_holds_its_own_tasks_duration_only(tmp_path, monkeypatch):
    """Another task's `simulate.duration_s` entry leaves a task's episodes reusable; its own
    entry re-simulates them."""
    from stages.simulate import simulation_key

    monkeypatch.chdir(ROOT)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())

    def key(task: str, durations) -> str:
        path = tmp_path / f"params_{len(list(tmp_path.iterdir()))}.yaml"
        path.write_text(yaml.safe_dump({**params, "simulate": {**params["simulate"], "duration_s": durations}}))
        monkeypatch.setenv("OCRA_PARAMS", str(path))
        return simulation_key(task)

    assert key("stack", {}) == key("stack", {"sweep": 8.0}) != key("stack", {"stack": 5.0})
    assert key("sweep", {"sweep": 8.0}) != key("sweep", {"sweep": 7.0})
    assert key("stack", 5.0) != key("stack", 6.0)  # one number for every task is every task's


def test_a_tasks_cameras_are_read_in_rig_order_and_checked(tmp_path):
    from pipeline.tasks import perceived_cameras, task_spec

    spec = task_spec("sweep", _params(tmp_path, cameras=["cam1"]))
    assert spec.cameras == ("cam1",) and perceived_cameras(["cam0", "cam1"], spec.cameras) == ["cam1"]
    assert perceived_cameras(["cam0", "cam1"], task_spec("stack", _params(tmp_path)).cameras) == ["cam0", "cam1"]
    with pytest.raises(ValueError, match=r"cameras: \['cam3'\] not in the rig \(its cameras: cam0, cam1\)"):
        perceived_cameras(["cam0", "cam1"], task_spec("sweep", _params(tmp_path, cameras=["cam3"])).cameras)
    with pytest.raises(ParamsError, match="names a camera twice"):
        task_spec("sweep", _params(tmp_path, cameras=["cam0", "cam0"]))
    with pytest.raises(ParamsError, match="is not a camera name"):
        task_spec("sweep", _params(tmp_path, cameras=["cam 0"]))


def test_make_demo_runs_the_demo_tasks_and_the_shared_stages_only(tmp_path):
    """stages.demo_targets: every stage of demo.tasks, the shared tactile models, and no stage
    of another task (weight_separation reads Weight Sort's forces: out when it is not a demo task)."""
    from stages.demo_targets import demo_targets

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["demo"] = {"tasks": ["stack"]}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    targets = demo_targets(ROOT / "dvc.yaml", path)
    assert "evaluate@stack" in targets and "simulate@stack" in targets and "tactile_pretrain" in targets
    assert not any(t.endswith(("@weight_sort", "@sweep")) for t in targets)
    assert "weight_separation" not in targets
    params["demo"] = {"tasks": ["stack", "weight_sort"]}
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    assert {"weight_separation", "evaluate@weight_sort"} <= set(demo_targets(ROOT / "dvc.yaml", path))
    params["demo"] = {"tasks": ["stack", "juggle"]}
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    with pytest.raises(ParamsError, match=r"demo.tasks names \['juggle'\], which tasks does not define"):
        demo_targets(ROOT / "dvc.yaml", path)


def test_a_twin_grasps_and_releases_as_the_task_of_its_world():
    """A twin (tasks.<twin>.world names another task: another depth backend, rig or camera set)
    is compared with that task in the reports, so it takes the same grasp and release. Only the
    grasp's offset may differ: it corrects its own perception's bias (Texture Sort's sensor depth
    grasps 5 mm towards the cameras, its stereo 2 mm; docs/status.md, stop 44)."""
    from dataclasses import replace

    from pipeline.tasks import task_spec

    tasks = yaml.safe_load((ROOT / "params.yaml").read_text())["tasks"]
    twins = {name: t["world"] for name, t in tasks.items()
             if t.get("world") not in (None, name) and t["world"] in tasks}
    assert {"texture_sort_sensor", "stack_single_view"} <= set(twins)
    for twin, world in twins.items():
        a, b = task_spec(twin), task_spec(world)
        assert (replace(a.grasp, offset_m=b.grasp.offset_m), a.release, a.picks) == (b.grasp, b.release, b.picks), twin
