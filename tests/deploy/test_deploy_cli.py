"""`ocra deploy`: the hardware check names what is missing, run refuses simulated adapters, and
one simulated trial runs from a frozen export."""

from __future__ import annotations

from pathlib import Path

import yaml
from typer.testing import CliRunner

from ocra.cli import app

ROOT = Path(__file__).resolve().parents[2]


def _project(tmp_path: Path, hardware: dict | None = None) -> Path:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    if hardware:
        params["deploy"]["hardware"].update(hardware)
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    return tmp_path


def test_check_passes_for_the_simulated_rig(tmp_path, monkeypatch):
    monkeypatch.chdir(_project(tmp_path))
    res = CliRunner().invoke(app, ["deploy", "check"])
    assert res.exit_code == 0, res.output
    assert "simulated" in res.output


def test_check_names_the_missing_sdk_and_port(tmp_path, monkeypatch):
    monkeypatch.chdir(_project(tmp_path, {"robot": "fairino", "gripper": "jodell"}))
    res = CliRunner().invoke(app, ["deploy", "check"], env={"COLUMNS": "400"})
    assert res.exit_code == 2
    out = " ".join(res.output.split())
    assert "fairino" in out.lower() and "/dev/ttyUSB0" in out


def test_run_refuses_simulated_adapters(tmp_path, monkeypatch):
    from ocra_policy.random_export import write_random_policy

    write_random_policy(tmp_path / "policy", unet_dims=(16, 32), feature_dim=32, horizon=8, n_action_steps=4,
                        num_inference_steps=2)
    rig = _sim_rig(tmp_path)
    monkeypatch.chdir(_project(tmp_path))
    res = CliRunner().invoke(app, ["deploy", "run", str(tmp_path / "policy"), "--rig", str(rig),
                                   "--manipulated", "cup"], env={"COLUMNS": "400"})
    assert res.exit_code == 2 and "drives real hardware" in " ".join(res.output.split())


def _sim_rig(tmp_path: Path) -> Path:
    """The simulated robot world's rig.json (cameras, pads, robot base), as a real rig would have."""
    import json

    from sim.robot_env import RobotWorld

    world = RobotWorld("stack", 100_000)
    try:
        (tmp_path / "rig.json").write_text(json.dumps(world.rig().to_dict()))
    finally:
        world.close()
    return tmp_path / "rig.json"


def test_one_simulated_trial_from_a_frozen_export(tmp_path, monkeypatch):
    from ocra_policy.random_export import write_random_policy

    write_random_policy(tmp_path / "models" / "stack" / "frozen" / "ours", unet_dims=(16, 32), feature_dim=32,
                        horizon=8, n_action_steps=4, num_inference_steps=2)
    monkeypatch.chdir(_project(tmp_path))
    video = tmp_path / "trial.mp4"
    res = CliRunner().invoke(app, ["deploy", "trial", "stack", "--max-s", "2", "--video", str(video)],
                             env={"COLUMNS": "400"})
    assert res.exit_code == 0, res.output
    assert "outcome" in res.output and video.is_file()
