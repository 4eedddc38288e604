"""Adding episodes to a simulated task simulates only the new ones: the kept episodes are the
same files (same inodes), and a changed simulation, a changed episode or a lost record makes
them again."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
TASK = "stack"


def _inodes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_ino for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture
def project(tmp_path, monkeypatch):
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["tasks"] = {TASK: {**params["tasks"][TASK], "episodes": 2}}
    params["simulate"].update(duration_s={TASK: 0.5}, distractors=[1, 1])
    params["tactile_sensor"]["enabled"] = False
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _set(project: Path, **changes) -> None:
    path = project / "params.yaml"
    params = yaml.safe_load(path.read_text())
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        target = params["tasks"][TASK] if section == "task" else params[section]
        target[key] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def test_adding_an_episode_simulates_only_that_one(project, capsys):
    from pipeline.tasks import raw_dir
    from stages.simulate import main as simulate
    from stages.simulate import sim_record_path

    simulate(task=TASK, workers=1)
    raw = raw_dir(TASK)
    eps = raw / "episodes"
    first = {e: _inodes(eps / e) for e in ("000000", "000001")}
    assert "2 episode(s) to simulate, 0 kept" in capsys.readouterr().err

    _set(project, task__episodes=3)
    simulate(task=TASK, workers=1)
    assert "1 episode(s) to simulate, 2 kept" in capsys.readouterr().err
    assert sorted(p.name for p in eps.iterdir()) == ["000000", "000001", "000002"]
    assert {e: _inodes(eps / e) for e in first} == first  # the same files, not copies
    record = json.loads(sim_record_path(raw).read_text())
    assert sorted(record["episodes"]) == ["000000", "000001", "000002"]

    # an episode whose contents changed is simulated again, the others stay
    meta = eps / "000001" / "meta.json"
    meta.write_text(meta.read_text() + " ")
    simulate(task=TASK, workers=1)
    assert "1 episode(s) to simulate, 2 kept" in capsys.readouterr().err
    assert _inodes(eps / "000000") == first["000000"] and _inodes(eps / "000001") != first["000001"]
    assert not meta.read_text().endswith(" ")

    # the robot's side of the task (its grasp, release rule, rotation labels) and the cameras its
    # perception reads are no simulation's
    _set(project, task__grasp={"approach": "top", "close_min_n": 1.0}, task__release="hold", task__rotation="yaw",
         task__cameras=["cam0"])
    simulate(task=TASK, workers=1)
    assert "0 episode(s) to simulate, 3 kept" in capsys.readouterr().err

    # fewer episodes: the extra one goes, the rest stay
    _set(project, task__episodes=2)
    simulate(task=TASK, workers=1)
    assert "0 episode(s) to simulate, 2 kept" in capsys.readouterr().err
    assert sorted(p.name for p in eps.iterdir()) == ["000000", "000001"]


def test_a_changed_simulation_or_a_lost_record_simulates_every_episode(project, capsys):
    from pipeline.tasks import raw_dir
    from stages.simulate import main as simulate
    from stages.simulate import sim_record_path

    simulate(task=TASK, workers=1)
    capsys.readouterr()
    _set(project, simulate__distractors=[0, 0])  # a param every episode depends on
    simulate(task=TASK, workers=1)
    assert "2 episode(s) to simulate, 0 kept" in capsys.readouterr().err
    sim_record_path(raw_dir(TASK)).unlink()
    simulate(task=TASK, workers=1)
    assert "2 episode(s) to simulate, 0 kept" in capsys.readouterr().err
