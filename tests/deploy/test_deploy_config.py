"""The deploy and evaluate sections: defaults, nested keys, validation, disjoint trial seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.config import ParamsError, load_section


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "params.yaml"
    p.write_text(text)
    return p


def test_empty_sections_give_the_defaults(tmp_path):
    p = write(tmp_path, "deploy: {}\n")
    d = load_section("deploy", p)
    assert d.rate_hz == 10.0 and d.dt == pytest.approx(0.1)
    assert d.horizon.execute_steps is None
    assert d.force.max_n <= d.force.ceiling_n
    assert d.hardware.robot == "sim" and d.hardware.jodell.slave_id == 9
    e = load_section("evaluate", p)
    assert e.trials == 20 and e.split == "test" and e.camera_override is None and e.variants == ["ours"]


def test_nested_values_and_overrides(tmp_path):
    p = write(
        tmp_path,
        "deploy:\n"
        "  safety: {workspace_mode: stop, workspace_max: [0.4, 0.4, 0.5]}\n"
        "  hardware: {gripper: jodell, jodell: {port: /dev/ttyUSB1}, realsense: {serials: {cam0: '0123'}}}\n"
        "evaluate:\n"
        "  camera_override: {camera: cam1, pos: [0.3, -0.5, 0.45], lookat: [0, 0.03, 0]}\n",
    )
    d = load_section("deploy", p, overrides={"deploy.grip_pid.kp": 0.5})
    assert d.safety.workspace_mode == "stop" and d.safety.workspace_max == (0.4, 0.4, 0.5)
    assert d.hardware.jodell.port == "/dev/ttyUSB1" and d.hardware.realsense.serials == {"cam0": "0123"}
    assert d.grip_pid.kp == 0.5
    e = load_section("evaluate", p)
    assert e.camera_override.camera == "cam1" and e.camera_override.fovy_deg == 50.0


@pytest.mark.parametrize(
    "text, needle",
    [
        ("deploy: {force: {max_n: 40, ceiling_n: 30}}", "min_n <= max_n <= ceiling_n"),
        ("deploy: {safety: {workspace_mode: ignore}}", "deploy.safety.workspace_mode"),
        ("deploy: {safety: {object_lost_frames: 0}}", "object_lost_frames"),
        ("deploy: {grip_pid: {anti_windup: none}}", "deploy.grip_pid.anti_windup"),
        ("deploy: {hardware: {jodell: {slave_id: 300}}}", "slave_id"),
        ("deploy: {horizon: {replan_lead_steps: 0}}", "replan_lead_steps"),
        ("deploy: {horizon: {prediction_nice: 20}}", "prediction_nice"),
        ("deploy: {horizon: {max_lead_fraction: 0.75}}", "max_lead_fraction"),
        ("evaluate: {camera_override: {camera: cam0, pos: [0, 0, 1], lookat: [0, 0, 1]}}", "lookat"),
    ],
)
def test_invalid_values_are_named(tmp_path, text, needle):
    p = write(tmp_path, text + "\n")
    section = text.split(":")[0]
    with pytest.raises(ParamsError, match=needle):
        load_section(section, p)


def test_trial_seeds_are_disjoint_from_demonstrations(tmp_path):
    e = load_section("evaluate", write(tmp_path, "evaluate: {trials: 3, seed_offset: {val: 500, test: 900}}\n"))
    seeds = e.trial_seeds(task_seed=1000, demonstrations=12)
    assert e.split == "test" and seeds == [1900, 1901, 1902]
    assert e.trial_seeds(task_seed=1000, demonstrations=12, split="val") == [1500, 1501, 1502]
    assert not set(seeds) & set(range(1000, 1012))
    with pytest.raises(ValueError, match="overlap the demonstration seeds"):
        e.trial_seeds(task_seed=0, demonstrations=600, split="val")




def test_the_paper_section_holds_the_novel_view(tmp_path):
    v = load_section("paper", write(tmp_path, "paper: {}\n")).view_generalisation
    assert v.task == "stack" and v.variants == ["ours", "ours@sensor"] and v.camera_override.camera == "cam1"
    v = load_section("paper", write(tmp_path, "paper: {view_generalisation: {task: weight_sort, camera_override: "
                                              "{camera: cam0, pos: [0, -0.5, 0.4], lookat: [0, 0, 0]}}}\n"))
    assert v.view_generalisation.task == "weight_sort" and v.view_generalisation.camera_override.fovy_deg == 50.0
    with pytest.raises(ParamsError, match="paper.view_generalisation.camera_override: .*fovy_deg: expected 5..150"):
        load_section("paper", write(tmp_path, "paper: {view_generalisation: {camera_override: "
                                              "{camera: cam1, pos: [0, -0.5, 0.4], lookat: [0, 0, 0], fovy_deg: 2}}}\n"))
    with pytest.raises(ParamsError, match="variants"):
        load_section("paper", write(tmp_path, "paper: {view_generalisation: {variants: []}}\n"))


def test_the_hold_rule_completes_when_the_plan_comes_to_rest():
    """A tool kept in hand: once carried, a plan slower than still_m_s for still_steps steps ends
    the trial (the grip force never drops); before the carry, or moving, it does not."""
    from deploy.config import ReleaseParams
    from deploy.release import ReleaseRule

    p = ReleaseParams(still_m_s=0.015, still_steps=3)
    shear = np.zeros(2)
    rule = ReleaseRule("hold", p, touch=True)
    rule.start(6.0)
    acts = [rule.step(6.0, 0.0, shear, s, 0.0).action for s in range(8)]  # at rest, never lifted
    assert set(acts) == {"carry"}
    acts = [rule.step(6.0, 0.05, shear, 8 + s, 0.1).action for s in range(5)]  # lifted, moving
    assert set(acts) == {"carry"}
    acts = [rule.step(6.0, 0.05, shear, 13 + s, v).action for s, v in enumerate([0.01, 0.01, 0.05, 0.01, 0.01])]
    assert set(acts) == {"carry"}  # a pause shorter than still_steps
    d = rule.step(6.0, 0.05, shear, 18, 0.01)
    assert d.action == "complete" and "rest" in d.why and d.grip_n == 6.0
    rule = ReleaseRule("set_down", p, touch=True)  # the other rules ignore the plan's speed
    rule.start(6.0)
    assert {rule.step(6.0, 0.05, shear, s, 0.0).action for s in range(10)} == {"carry"}
    with pytest.raises(ValueError, match="still_m_s"):
        ReleaseParams(still_steps=0)
