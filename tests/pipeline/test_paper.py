"""The paper-reproduction report (pipeline/paper/, stages/paper.py) on small metrics files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from ocra_policy.config import VARIANT_TITLES, VARIANTS
from pipeline import paper
from pipeline.stats import wilson_interval

ROOT = Path(__file__).resolve().parents[2]


def small_reference() -> dict:
    """Two tables: one with a claim over two tasks, one single-cell table from another file."""
    return {"schema": paper.REFERENCE_SCHEMA, "tables": [
        {"key": "table_1", "title": "Table I", "columns": ["success", "process_failure", "outcome_failure"],
         "claim": {"text": "Ours ahead", "better": "ours", "worse": ["dp_rgb"]},
         "rows": [
             {"task": "stack", "row": "ours", "variant": "ours", "metrics": "metrics/evaluate/stack.json",
              "paper": 0.9},
             {"task": "stack", "row": "dp_rgb", "variant": "dp_rgb", "metrics": "metrics/evaluate/stack.json",
              "paper": None},
             {"task": "scoop", "row": "ours", "variant": "ours", "metrics": "metrics/evaluate/scoop.json",
              "paper": 0.7},
             {"task": "scoop", "row": "dp_rgb", "variant": "dp_rgb", "metrics": "metrics/evaluate/scoop.json",
              "paper": None}]},
        {"key": "view_generalisation", "title": "Views", "columns": ["success"],
         "rows": [{"task": "stack", "row": "novel", "variant": "ours", "title": "Ours, novel view",
                   "metrics": "metrics/paper/view_generalisation.json", "paper": 1.0, "paper_trials": 10}]},
    ]}


def entry(success: int, process: int, n: int = 20) -> dict:
    """A variant's entry as stages/evaluate.py writes it (counts -> fractions)."""
    out = n - success - process
    return {"success": success / n, "process_failure": process / n, "outcome_failure": out / n,
            "trials": n, "split": "test"}


def trials_list(success: int, reasons: list[tuple[str, str]]) -> list[dict]:
    return [{"outcome": "success", "reason": "upright on the brown box"}] * success + [
        {"outcome": o, "reason": r} for o, r in reasons]


DP_FAILURES = [("process_failure", "stall: the object was never lifted")] * 6 + [
    ("process_failure", "collision (gripper force 76 N, context moved 0 mm)")] * 2 + [
    ("outcome_failure", "ended off the brown box (offset [157.0, -41.0] mm, bottom -80 mm above its top)")]


def build(metrics: dict, trials: dict | None = None, tasks=("stack",)) -> paper.PaperReport:
    ref = paper.parse_reference(small_reference(), known_variants=VARIANTS, variant_titles=VARIANT_TITLES)
    return paper.build_report(ref, tasks, "stereo", metrics, trials or {})


def stack_metrics(ours=(11, 9), dp=(11, 8)) -> dict:
    return {"metrics/evaluate/stack.json": {"ours": entry(*ours), "dp_rgb": entry(*dp)}}


def cell(report: paper.PaperReport, table: str, task: str, row: str) -> paper.Cell:
    t = next(t for t in report.tables if t.ref.key == table)
    return next(c for c in t.cells if c.ref.task == task and c.ref.row == row)


# ----------------------------------------------------------------------------- the reference


def test_the_shipped_reference_holds_only_the_numbers_our_issues_give():
    ref = paper.load_reference(ROOT / "paper" / "reference.yaml", VARIANTS, VARIANT_TITLES)
    numbers = {(t.key, r.task, r.row): r.paper for t in ref.tables for r in t.rows}
    given = {k: v for k, v in numbers.items() if v is not None}
    assert given == {
        ("table_1", "scoop", "ours"): 0.7, ("table_1", "pour", "ours"): 0.7, ("table_1", "sweep", "ours"): 1.0,
        ("table_2", "fragile_cup", "ours"): 0.9, ("table_2", "weight_sort", "ours"): 0.9,
        ("table_2", "texture_sort", "ours"): 0.9, ("table_2", "fragile_cup", "ours_wo_tactile"): 0.6,
        ("table_2", "weight_sort", "ours_wo_tactile"): 0.3, ("table_2", "texture_sort", "ours_wo_tactile"): 0.3,
        ("table_3", "texture_sort", "ours"): 0.9, ("table_3", "texture_sort", "ours_wo_pretrain"): 0.3,
        ("table_3", "texture_sort", "ours_wo_fusion"): 0.3,
        ("view_generalisation", "stack", "ours_novel_view"): 1.0,
        ("view_generalisation", "stack", "ours_novel_view_sensor"): 1.0,
        ("depth", "stack", "sensor_depth"): 0.6, ("depth", "texture_sort", "sensor_depth"): 0.5,
        ("depth", "texture_sort", "default_depth"): 0.9}
    # Table III: Texture Sort and, beyond the paper, Weight Sort (null); view generalisation with
    # fused depth beyond the paper (null); every other cell is there, as null
    assert len(numbers) == 12 + 6 + 3 + 3 + 3 + 4
    view = next(t for t in ref.tables if t.key == "view_generalisation").rows[0]
    assert view.paper_trials == 10 and view.metrics == "metrics/paper/view_generalisation.json"
    assert view.trials == "reports/paper/view_generalisation/stack/ours/trials.json"
    sensor = next(t for t in ref.tables if t.key == "view_generalisation").rows[1]
    assert sensor.variant == "ours@sensor" and sensor.depth_backend.startswith("sensor")
    fused = next(t for t in ref.tables if t.key == "view_generalisation").rows[2]
    assert fused.variant == "ours@fused" and fused.paper is None and fused.depth_backend.startswith("fused")


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["tables"][0]["rows"][0].update(paper=90), r"tables\[0\] \(table_1\)\.rows\[0\]\.paper: .*fraction"),
    (lambda d: d["tables"][0]["rows"][1].pop("metrics"), r"rows\[1\]: missing required key\(s\) metrics"),
    (lambda d: d["tables"][0]["rows"][1].update(variant="dp_rbg"), r"rows\[1\]\.variant: unknown variant 'dp_rbg'"),
    (lambda d: d["tables"][0]["rows"][1].update(variant="dp_rbg@sensor"), r"unknown variant 'dp_rbg@sensor'"),
    (lambda d: d["tables"][0]["claim"].update(worse=["dp_wo_oc"]), r"claim\.worse: 'dp_wo_oc' is not a row"),
    (lambda d: d["tables"][0].update(columns=["proc"]), r"\.columns: expected a list that starts with success"),
    (lambda d: d["tables"][1]["rows"][0].update(sucess=1.0), r"unknown key\(s\) sucess"),
    (lambda d: d.update(schema="ocra.paper_reference/0"), r"schema: expected 'ocra.paper_reference/1'"),
    (lambda d: d["tables"][1].update(key="table_1"), r"tables\[1\]\.key: 'table_1' is used twice"),
    (lambda d: d["tables"][0]["rows"][0].update(evidence=[{"what": "depth", "metrics": "m.csv", "key": "k"}]),
     r"rows\[0\]\.evidence\[0\]\.metrics: expected a .json metrics file"),
    (lambda d: d["tables"][0]["rows"][0].update(evidence=[{"what": "depth", "metrics": "m.json"}]),
     r"rows\[0\]\.evidence\[0\]: missing required key\(s\) key"),
])
def test_a_malformed_reference_names_the_field(edit, message):
    data = small_reference()
    edit(data)
    with pytest.raises(paper.ReferenceError, match=message):
        paper.parse_reference(data, known_variants=VARIANTS)


def test_reference_file_that_is_not_yaml_or_missing(tmp_path):
    bad = tmp_path / "reference.yaml"
    bad.write_text("tables: [unclosed\n")
    with pytest.raises(paper.ReferenceError, match="reference.yaml: not valid YAML"):
        paper.load_reference(bad)
    with pytest.raises(paper.ReferenceError, match="missing"):
        paper.load_reference(tmp_path / "none.yaml")


# ----------------------------------------------------------------------------- cells


def test_measured_cell_rates_intervals_and_disagreement():
    report = build(stack_metrics(ours=(11, 9)))
    ours = cell(report, "table_1", "stack", "ours")
    assert ours.status == "measured" and ours.trials == 20
    assert ours.success.value == 0.55 and ours.success.ci95 == wilson_interval(11, 20)
    assert ours.rates["process_failure"].ci95 == wilson_interval(9, 20)
    assert ours.rates["outcome_failure"].ci95 == wilson_interval(0, 20)
    assert ours.success.ci95[1] < 0.9 and ours.disagrees is True  # the paper's 0.90 is above 34%-74%
    assert cell(report, "table_1", "stack", "dp_rgb").disagrees is None  # the paper gives no number
    inside = build(stack_metrics(ours=(17, 3)))  # 85% (64%-95%) holds 0.90
    assert cell(inside, "table_1", "stack", "ours").disagrees is False
    assert cell(inside, "table_1", "stack", "ours").depth_backend == "stereo"


def test_not_run_and_skipped_statuses():
    metrics = {"metrics/evaluate/stack.json": {"ours": entry(18, 2)}, "metrics/evaluate/scoop.json": None}
    report = build(metrics, tasks=("stack",))
    assert cell(report, "table_1", "scoop", "ours").status == "not run: task scoop is not in params.yaml tasks"
    assert cell(report, "table_1", "stack", "dp_rgb").status == (
        "not run: metrics/evaluate/stack.json has no variant dp_rgb")
    assert cell(report, "view_generalisation", "stack", "novel").status == (
        "not run: metrics/paper/view_generalisation.json missing")
    report = build({"metrics/evaluate/scoop.json": {"skipped": "a recorded task"},
                    "metrics/evaluate/stack.json": {"ours": {"skipped": "no export"}, "dp_rgb": entry(1, 1)}},
                   tasks=("stack", "scoop"))
    assert cell(report, "table_1", "scoop", "ours").status == "skipped: a recorded task"
    assert cell(report, "table_1", "stack", "ours").status == "skipped: no export"
    assert not cell(report, "table_1", "stack", "ours").measured
    assert cell(report, "table_1", "stack", "ours").disagrees is None


def test_malformed_metrics_name_the_file_and_key():
    with pytest.raises(paper.PaperInputError, match=r"metrics/evaluate/stack.json: ours.success"):
        build({"metrics/evaluate/stack.json": {"ours": {**entry(5, 5), "success": "high"}}})
    with pytest.raises(paper.PaperInputError, match=r"ours.trials: expected a positive whole number"):
        build({"metrics/evaluate/stack.json": {"ours": {**entry(5, 5), "trials": 0}}})
    with pytest.raises(paper.PaperInputError, match=r"0.33 is not a whole number of 20 trials"):
        build({"metrics/evaluate/stack.json": {"ours": {**entry(5, 5), "success": 0.33}}})


def test_reason_categories_and_failure_breakdown():
    assert paper.reason_category("stall: the object was never lifted") == "stall"
    assert paper.reason_category("collision (gripper force 76 N, context moved 0 mm)") == "collision"
    assert paper.reason_category("ended tipped over (16 deg), off the black tray") == "ended tipped over"
    assert paper.reason_category("safety stop: object_lost") == "safety stop"
    groups = paper.failure_breakdown(trials_list(11, DP_FAILURES), "t.json")
    assert [(g.outcome, g.category, g.count) for g in groups] == [
        ("process_failure", "stall", 6), ("process_failure", "collision", 2),
        ("outcome_failure", "ended off the brown box", 1)]
    assert groups[0].example == "stall: the object was never lifted"
    with pytest.raises(paper.PaperInputError, match=r"t.json: trial 0: expected a mapping with 'outcome'"):
        paper.failure_breakdown([{"outcome": "success"}], "t.json")


def test_cells_read_their_trials_and_note_a_stale_file():
    trials = {"reports/evaluate/stack/dp_rgb/trials.json": trials_list(11, DP_FAILURES),
              "reports/evaluate/stack/ours/trials.json": trials_list(17, DP_FAILURES[:2])}
    report = build(stack_metrics(ours=(18, 2), dp=(11, 8)), trials)
    dp = cell(report, "table_1", "stack", "dp_rgb")
    assert [g.count for g in dp.failures] == [6, 2, 1] and dp.failures_note == ""
    ours = cell(report, "table_1", "stack", "ours")  # 19 trials in the file, 20 in the metrics
    assert ours.failures_note == ("reports/evaluate/stack/ours/trials.json holds 19 trials, "
                                  "metrics/evaluate/stack.json counts 20")
    assert "stall" in paper.failures_text(dp) and "6x stall (process failure" in paper.failures_text(dp)
    missing = build(stack_metrics())
    assert cell(missing, "table_1", "stack", "ours").failures_note == "reports/evaluate/stack/ours/trials.json missing"


def test_without_trials_json_the_failures_come_from_evaluates_report(tmp_path):
    from stages.evaluate import summarize, table_markdown

    seeds = iter(range(200000, 200040))
    trials = {v: [dict(t, seed=next(seeds)) for t in ts] for v, ts in
              {"ours": trials_list(18, DP_FAILURES[:2]), "dp_rgb": trials_list(11, DP_FAILURES)}.items()}
    metrics = {v: summarize(ts, "test") for v, ts in trials.items()}
    (tmp_path / "reports" / "evaluate").mkdir(parents=True)
    (tmp_path / "reports" / "evaluate" / "stack.md").write_text(table_markdown("stack", metrics, trials))
    (tmp_path / "metrics" / "evaluate").mkdir(parents=True)
    (tmp_path / "metrics" / "evaluate" / "stack.json").write_text(json.dumps(metrics))
    ref = paper.parse_reference(small_reference(), known_variants=VARIANTS, variant_titles=VARIANT_TITLES)
    read_metrics, read_trials = paper.read_inputs(ref, tmp_path)
    from_report = paper.build_report(ref, ["stack"], "stereo", read_metrics, read_trials)
    from_json = build({"metrics/evaluate/stack.json": metrics},
                      {f"reports/evaluate/stack/{v}/trials.json": ts for v, ts in trials.items()})
    for row in ("ours", "dp_rgb"):
        assert cell(from_report, "table_1", "stack", row).failures == cell(from_json, "table_1", "stack", row).failures
        assert cell(from_report, "table_1", "stack", row).failures_note == ""
    assert [g.count for g in cell(from_report, "table_1", "stack", "dp_rgb").failures] == [6, 2, 1]
    # a report that lists fewer failures than the metrics count is noted, not trusted silently
    (tmp_path / "metrics" / "evaluate" / "stack.json").write_text(json.dumps(dict(metrics, ours=entry(17, 0))))
    stale = paper.build_report(ref, ["stack"], "stereo", *paper.read_inputs(ref, tmp_path))
    assert cell(stale, "table_1", "stack", "ours").failures_note == (
        "reports/evaluate/stack.md lists 2 failed trials of ours, metrics/evaluate/stack.json counts 3")
    # neither file: the breakdown is missing and says which file
    (tmp_path / "reports" / "evaluate" / "stack.md").write_text("# Closed-loop evaluation: stack\n\nSkipped: none.\n")
    gone = paper.build_report(ref, ["stack"], "stereo", *paper.read_inputs(ref, tmp_path))
    assert cell(gone, "table_1", "stack", "ours").failures_note == "reports/evaluate/stack/ours/trials.json missing"


# ----------------------------------------------------------------------------- claims


def test_ordering_verdicts_and_interval_separation():
    both = {"metrics/evaluate/scoop.json": {"ours": entry(14, 6), "dp_rgb": entry(12, 8)}}
    separated = build({**stack_metrics(ours=(19, 1), dp=(8, 12)), **both}, tasks=("stack", "scoop")).tables[0].claim
    assert separated.verdict == "holds" and separated.separated == 1  # stack separates, scoop (70 vs 60) not
    assert [(p.task, p.verdict, p.separated) for p in separated.pairs] == [
        ("stack", "holds", True), ("scoop", "holds", False)]
    reversed_ = build({**stack_metrics(ours=(8, 12), dp=(11, 9)), **both}, tasks=("stack", "scoop")).tables[0].claim
    assert reversed_.verdict == "does not hold" and reversed_.pairs[0].verdict == "does not hold"
    tie = build(stack_metrics(ours=(10, 10), dp=(10, 10))).tables[0].claim
    assert tie.pairs[0].verdict == "does not hold"  # ahead means strictly above
    partial = build(stack_metrics(ours=(19, 1), dp=(8, 12))).tables[0].claim  # scoop not run
    assert partial.verdict == "can't be checked" and len(partial.checked) == 1
    assert partial.summary().startswith("can't be checked: ahead on 1 of 1 measured comparison(s) (1 of 2")
    assert build({}).tables[1].claim is None


def test_where_we_differ_is_built_from_the_measured_failures():
    trials = {"reports/evaluate/stack/ours/trials.json": trials_list(8, DP_FAILURES + [DP_FAILURES[0]] * 3)}
    report = build(stack_metrics(ours=(8, 11), dp=(11, 9)), trials)
    text = paper.where_we_differ(report.tables[0])
    assert ("stack / Ours: we measure 40% (22%-61%) over 20 trials, the paper reports 90%, above our 95 % "
            "interval") in text
    assert "9x stall (process failure" in text and "2x collision" in text
    assert "On stack, Ours (40% (22%-61%)) is not ahead of DP (RGB) (55% (34%-74%))" in text
    assert "2 of 4 cell(s) not measured: not run: task scoop is not in params.yaml tasks" in text
    agree = paper.where_we_differ(build(stack_metrics(ours=(19, 1), dp=(5, 15))).tables[0])
    assert agree.startswith("No difference in the numbers") and "disagree" not in agree


def test_where_we_differ_quotes_a_rows_measured_evidence():
    """A row's `evidence` (a metrics file and a dotted key) is quoted where the row differs from
    the paper, 'missing' where the file or key is absent, and kept in metrics/paper.json."""
    data = small_reference()
    data["tables"][0]["rows"][0]["evidence"] = [
        {"what": "depth error on the cup (mm)", "metrics": "metrics/depth/stack.json",
         "key": "object_median_abs_err_mm"},
        {"what": "cam0 valid", "metrics": "metrics/quality/stack.json", "key": "object_depth_valid.cam0"},
        {"what": "chamfer (mm)", "metrics": "metrics/clouds/stack.json", "key": "chamfer_mm"}]
    ref = paper.parse_reference(data, known_variants=VARIANTS, variant_titles=VARIANT_TITLES)
    metrics = {**stack_metrics(ours=(8, 11)), "metrics/depth/stack.json": {"object_median_abs_err_mm": 5.1746},
               "metrics/quality/stack.json": {"object_depth_valid": {"cam0": 0.7356}}}
    report = paper.build_report(ref, ("stack",), "stereo", metrics, {})
    text = paper.where_we_differ(report.tables[0])
    assert ("; measured: depth error on the cup (mm) 5.17, cam0 valid 0.736, chamfer (mm) missing") in text
    ours = paper.report_metrics(report)["table_1"]["cells"]["stack"]["ours"]
    assert ours["evidence"] == {"depth error on the cup (mm)": 5.1746, "cam0 valid": 0.7356, "chamfer (mm)": None}
    reads = paper.read_inputs(ref, ROOT / "nowhere")[0]
    assert {"metrics/depth/stack.json", "metrics/quality/stack.json", "metrics/clouds/stack.json"} <= set(reads)


# ----------------------------------------------------------------------------- outputs


def test_report_metrics_keys():
    view_metrics = {"metrics/paper/view_generalisation.json": {"ours": entry(10, 0, 10)}}
    report = build({**stack_metrics(ours=(11, 9), dp=(5, 15)), **view_metrics})
    m = paper.report_metrics(report)
    assert set(m) == {"table_1", "view_generalisation"}
    ours = m["table_1"]["cells"]["stack"]["ours"]
    assert {k: ours[k] for k in ("paper", "ours", "trials", "status", "disagrees", "depth_backend")} == {
        "paper": 0.9, "ours": 0.55, "trials": 20, "status": "measured", "disagrees": True, "depth_backend": "stereo"}
    assert ours["ci95"] == [round(x, 4) for x in wilson_interval(11, 20)]
    assert ours["process_failure"]["ours"] == 0.45 and ours["outcome_failure"]["ci95"] == [0.0, 0.1611]
    assert m["table_1"]["cells"]["scoop"]["ours"] == {
        "paper": 0.7, "ours": None, "ci95": None, "trials": None,
        "status": "not run: task scoop is not in params.yaml tasks",
        "disagrees": None, "depth_backend": "stereo", "metrics": "metrics/evaluate/scoop.json", "variant": "ours",
        "process_failure": {"ours": None, "ci95": None}, "outcome_failure": {"ours": None, "ci95": None}}
    assert m["table_1"]["ordering"] == {"claim": "Ours ahead", "verdict": "can't be checked", "comparisons": 2,
                                        "checked": 1, "separated": 0}  # 55% (34%-74%) vs 25% (11%-47%)
    view = m["view_generalisation"]["cells"]["stack"]["novel"]
    assert view["ours"] == 1.0 and view["paper_trials"] == 10 and view["disagrees"] is False
    assert "process_failure" not in view and "ordering" not in m["view_generalisation"]
    md = paper.render_markdown(report)
    assert "| stack | Ours | stereo (stands in for VGGT) | 55% (34%-74%) | 90% | **disagrees** |" in md
    assert "| stack | Ours, novel view | stereo (stands in for VGGT) | 100% (72%-100%) | 100% (10/10) | agrees |" in md


PARAMS = {"tasks": {"stack": {"source": "sim", "episodes": 2}}, "depth": {"backend": "sensor"}}


def write_tree(root: Path, reference: dict) -> None:
    (root / "paper").mkdir(parents=True)
    (root / "paper" / "reference.yaml").write_text(yaml.safe_dump(reference))
    (root / "params.yaml").write_text(yaml.safe_dump(PARAMS))
    (root / "metrics" / "evaluate").mkdir(parents=True)
    (root / "metrics" / "evaluate" / "stack.json").write_text(
        json.dumps({"ours": entry(18, 2), "dp_rgb": entry(11, 8)}))
    folder = root / "reports" / "evaluate" / "stack" / "dp_rgb"
    folder.mkdir(parents=True)
    (folder / "trials.json").write_text(json.dumps(trials_list(11, DP_FAILURES)))


def test_stage_writes_the_report_the_picture_and_the_metrics(tmp_path, monkeypatch):
    from stages import paper as stage

    write_tree(tmp_path, small_reference())
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OCRA_PARAMS", str(tmp_path / "params.yaml"))
    stage.main()
    md = (tmp_path / "reports" / "paper.md").read_text()
    assert "depth.backend: sensor" in md and "| stack | DP (RGB) | sensor (stands in for VGGT) |" in md
    assert "6x stall (process failure" in md and "not run: task scoop is not in params.yaml tasks" in md
    png = (tmp_path / "reports" / "paper.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    m = json.loads((tmp_path / "metrics" / "paper.json").read_text())
    assert m["table_1"]["cells"]["stack"]["dp_rgb"]["failures"] == {
        "process_failure/stall": 6, "process_failure/collision": 2, "outcome_failure/ended off the brown box": 1}
    assert m["table_1"]["cells"]["stack"]["ours"]["depth_backend"] == "sensor"
    assert not list(tmp_path.rglob(".*.tmp-*"))  # written atomically: no temporaries left


def test_stage_exits_with_the_field_when_the_reference_is_malformed(tmp_path, monkeypatch):
    from stages import paper as stage

    reference = small_reference()
    reference["tables"][0]["rows"][2]["paper"] = "70%"
    write_tree(tmp_path, reference)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("OCRA_PARAMS", str(tmp_path / "params.yaml"))
    with pytest.raises(SystemExit, match=r"error: paper/reference.yaml: tables\[0\] \(table_1\)\.rows\[2\]\.paper"):
        stage.main()
    assert not (tmp_path / "reports" / "paper.md").exists()


def test_with_the_papers_trial_count_both_intervals_must_exclude_the_other():
    """10/10 in the paper spans 72-100 %: 18/20 (70-97 %) misses 100 % but is no disagreement;
    12/20 (39-78 %) lies outside the paper's interval too, and 0/20 far outside."""
    for success, disagrees in ((18, False), (12, True), (0, True)):
        report = build({"metrics/paper/view_generalisation.json": {"ours": entry(success, 20 - success)}})
        c = cell(report, "view_generalisation", "stack", "novel")
        assert c.paper_ci95 == wilson_interval(10, 10) and c.disagrees is disagrees, success
    # without a trial count, only our interval decides
    assert cell(build(stack_metrics(ours=(11, 9))), "table_1", "stack", "ours").disagrees is True
