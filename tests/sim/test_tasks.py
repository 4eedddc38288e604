"""The task-world registry: worlds by name or dotted path, clear errors for a broken world, and
a spec whose prompts disagree with its world's (also through `ocra params check`)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from pipeline.formats import Prompts
from sim.tasks import known_worlds, load_world, world_for

ROOT_PARAMS = Path(__file__).resolve().parents[2] / "params.yaml"


def test_current_worlds_and_their_entries():
    assert {"stack", "weight_sort"} <= set(known_worlds())
    stack, ws = load_world("stack"), load_world("weight_sort")
    assert stack.prompts == Prompts("red cup", ("brown box",)) and stack.duration_s == 4.5
    assert ws.prompts == Prompts("red cup", ("white tray", "black tray")) and ws.duration_s == 5.0
    assert [ws.episode_variant(n) for n in range(3)] == ["empty", "weighted", "empty"]
    assert stack.episode_variant(1) is None and stack.movable_context == ()


def test_world_by_dotted_path_and_broken_worlds(tmp_path, monkeypatch):
    pkg = tmp_path / "reg_worlds"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "halfway.py").write_text("from pipeline.formats import Prompts\nPROMPTS = Prompts('red cup')\n")
    (pkg / "bad_movable.py").write_text(
        "from sim.tasks.stack import DURATION_S, PROMPTS, demonstrator, judge, scene  # noqa: F401\n"
        "MOVABLE_CONTEXT = ('green box',)\n")
    (pkg / "bad_crush.py").write_text(
        "from sim.tasks.stack import DURATION_S, PROMPTS, demonstrator, judge, scene  # noqa: F401\n"
        "CRUSH_N = 0\n")
    (pkg / "text_crush.py").write_text(
        "from sim.tasks.stack import DURATION_S, PROMPTS, demonstrator, judge, scene  # noqa: F401\n"
        "CRUSH_N = 'four'\n")
    (pkg / "bad_picks.py").write_text(
        "from sim.tasks.stack import DURATION_S, PROMPTS, demonstrator, judge, scene  # noqa: F401\n"
        "PICKS = 1.5\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ValueError, match="PICKS must be a whole number >= 1, got 1.5"):
        load_world("reg_worlds.bad_picks")
    with pytest.raises(ValueError, match="lacks DURATION_S, scene, demonstrator, judge"):
        load_world("reg_worlds.halfway")
    with pytest.raises(ValueError, match="MOVABLE_CONTEXT names \\['green box'\\]"):
        load_world("reg_worlds.bad_movable")
    with pytest.raises(ValueError, match="CRUSH_N must be a positive force"):
        load_world("reg_worlds.bad_crush")
    with pytest.raises(ValueError, match="CRUSH_N must be a positive force in N \\(a number\\), got 'four'"):
        load_world("reg_worlds.text_crush")
    with pytest.raises(ValueError, match="unknown task world 'reg_worlds.nowhere'"):
        load_world("reg_worlds.nowhere")


def _params(tmp_path, **stack):
    params = yaml.safe_load(ROOT_PARAMS.read_text())
    params["tasks"] = {"my_stack": {"source": "sim", "world": "stack", **stack}}
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def test_spec_prompts_must_be_the_worlds(tmp_path):
    from ocra.cli import app

    good = _params(tmp_path, prompts={"manipulated": "red cup", "context": ["brown box"]})
    assert world_for("my_stack", good).name == "stack"  # the task names its world
    assert CliRunner().invoke(app, ["params", "check", "--params", str(good)]).exit_code == 0
    bad = _params(tmp_path, prompts={"manipulated": "blue cup", "context": ["brown box"]})
    with pytest.raises(ValueError, match="tasks.my_stack.prompts .*disagree with world 'stack'"):
        world_for("my_stack", bad)
    res = CliRunner().invoke(app, ["params", "check", "--params", str(bad)])
    assert res.exit_code == 2 and "disagree" in res.output
    unknown = _params(tmp_path, world="juggle")
    res = CliRunner().invoke(app, ["params", "check", "--params", str(unknown)])
    assert res.exit_code == 2 and "unknown task world 'juggle'" in res.output
