"""reports/rigs.md: a world's stage metrics per rig beside the targets (pipeline/rigs.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.rigs import RigsInputError, checks, render_markdown, rig_groups, rig_label, rig_rows
from pipeline.tasks import TaskSpec

TASKS = {
    "stack": TaskSpec(),
    "stack_converging": TaskSpec(world="stack", params={"simulate.rig": "converging"}),
    "stack_randomised": TaskSpec(world="stack", params={"simulate.randomise.rig": True,
                                                        "simulate.randomise.lights": True}),
    "stack_single_view": TaskSpec(world="stack", params={"depth.backend": "sensor"}),  # not a rig
    "sweep": TaskSpec(),
}


def _metrics(root: Path, task: str, depth_err: float, drift: float, success: float, ci: list[float]) -> None:
    for stage, doc in (("depth", {"object_median_abs_err_mm": depth_err, "object_valid_fraction": 0.9}),
                       ("trajectories", {"body_point_err_mm_median": 2.0, "drift_mm_median": drift}),
                       ("evaluate", {"ours": {"success": success, "ci95": {"success": ci}}})):
        (root / stage).mkdir(parents=True, exist_ok=True)
        (root / stage / f"{task}.json").write_text(json.dumps(doc))


def test_rig_groups_hold_the_worlds_run_on_other_rigs_and_nothing_else():
    assert rig_groups(TASKS) == {"stack": ["stack", "stack_converging", "stack_randomised"]}
    assert rig_label(TASKS["stack_randomised"]) == "randomised: rig, lights"
    assert rig_label(TASKS["stack"]) == "parallel"


def test_rig_rows_mark_each_target_and_say_what_is_missing(tmp_path: Path):
    _metrics(tmp_path, "stack", 5.2, 2.6, 1.0, [0.84, 1.0])
    _metrics(tmp_path, "stack_converging", 4.0, 5.8, 0.9, [0.70, 0.97])
    _metrics(tmp_path, "stack_randomised", 11.7, 4.0, 0.6, [0.39, 0.78])
    rows = rig_rows(TASKS, rig_groups(TASKS)["stack"], tmp_path)
    got = {(c["task"], c["figure"]): c["ok"] for c in checks(rows)}
    # the nominal pair is held to the trajectory targets only
    assert ("stack", "object depth err mm") not in got and got[("stack", "drift median mm")] is True
    assert got[("stack_converging", "object depth err mm")] is True
    assert got[("stack_converging", "drift median mm")] is False
    assert got[("stack_converging", "success")] is True and got[("stack_randomised", "success")] is False
    assert got[("stack_randomised", "object depth err mm")] is False
    md = render_markdown("stack", rows)
    assert "| stack_converging | converging | stereo | 4 ✔ | 0.9 ✔ | - | - | 2 ✔ | 5.8 ✘ | 90 % (70-97) ✔ |" in md
    # a task without metrics reads "-", never an error
    (tmp_path / "depth" / "stack_randomised.json").unlink()
    assert rig_rows(TASKS, ["stack_randomised"], tmp_path)[0].figures["object depth err mm"] is None
    # a metrics file that is there but broken is named, not read as missing
    (tmp_path / "trajectories" / "stack_randomised.json").write_text("{not json")
    with pytest.raises(RigsInputError, match=r"trajectories/stack_randomised.json: not readable as JSON"):
        rig_rows(TASKS, ["stack_randomised"], tmp_path)
