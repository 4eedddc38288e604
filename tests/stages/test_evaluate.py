"""The evaluate stage on one short trial of a tiny, randomly initialised exported policy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_evaluate_writes_metrics_videos_and_table(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # tasks and params from the project's params.yaml
    from ocra_policy.random_export import write_random_policy
    from deploy.evaluation_params import EvaluateParams
    from pipeline.video import probe_frame_count
    from sim.config import SimConfig
    from stages.evaluate import OUTCOMES, run

    write_random_policy(tmp_path / "models" / "ours", unet_dims=(16, 32), feature_dim=32, horizon=8,
                        n_action_steps=4, num_inference_steps=3)
    params = EvaluateParams(trials=1, max_trial_s=3.0, variants=["ours"])
    reports = tmp_path / "reports" / "stack"
    metrics = run("stack", params, ["ours"], models=tmp_path / "models", metrics_file=tmp_path / "m" / "stack.json",
                  reports=reports, sim_cfg=SimConfig(distractors=(2, 2)))
    m = json.loads((tmp_path / "m" / "stack.json").read_text())
    assert m == metrics and set(m["ours"]) == set(OUTCOMES) | {"trials", "split", "ci95"}
    assert m["ours"]["trials"] == 1 and sum(m["ours"][k] for k in OUTCOMES) == pytest.approx(1.0)
    assert m["ours"]["split"] == "test" and set(m["ours"]["ci95"]) == set(OUTCOMES)
    for k in OUTCOMES:  # one trial: the rate that happened spans [0.21, 1], the others [0, 0.79]
        lo, hi = m["ours"]["ci95"][k]
        assert (lo, hi) == ((0.2065, 1.0) if m["ours"][k] == 1.0 else (0.0, 0.7935)), (k, lo, hi)
    video = reports / "ours" / "trial_00.mp4"
    assert video.is_file() and probe_frame_count(video) > 15
    from deploy.trace import TrialTrace, trace_path

    trace = TrialTrace.load(trace_path(video))  # what `ocra show trial` draws
    assert len(trace.step) == json.loads((reports / "ours" / "trials.json").read_text())[0]["steps"]
    trials = json.loads((reports / "ours" / "trials.json").read_text())
    assert trials[0]["reason"] and trials[0]["seed"] == params.seed_offset["test"]  # Stack's seed is 0
    table = (tmp_path / "reports" / "stack.md").read_text()
    assert "| Method | Success | Proc. Fail. | Out. Fail. |" in table and "| Ours |" in table
    assert "Split: **test** (seeds 200000-200000), 1 trials per variant" in table
    assert "(21%-100%)" in table or "(0%-79%)" in table


def test_view_generalisation_moves_the_named_camera_and_says_so(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    from ocra_policy.random_export import write_random_policy
    from deploy.evaluation_params import CameraOverride, EvaluateParams, PaperParams, ViewGeneralisationParams
    from sim.config import SimConfig
    from stages.evaluate import run_view_generalisation

    write_random_policy(tmp_path / "models" / "ours", unet_dims=(16, 32), feature_dim=32, horizon=8,
                        n_action_steps=4, num_inference_steps=3)
    view = CameraOverride("cam1", (0.40, -0.32, 0.30), (0.10, 0.02, 0.02), 40.0)
    paper = PaperParams(ViewGeneralisationParams("stack", ["ours"], view))  # ours@sensor: the next tests
    reports = tmp_path / "reports" / "stack"
    m = run_view_generalisation(EvaluateParams(trials=1, max_trial_s=1.0, video=False), paper,
                                models=tmp_path / "models", metrics_file=tmp_path / "view.json", reports=reports,
                                sim_cfg=SimConfig(distractors=(2, 2)))
    assert m["ours"]["trials"] == 1 and (tmp_path / "view.json").is_file() and list(m) == ["ours"]
    table = (tmp_path / "reports" / "stack.md").read_text()
    assert "Camera override: cam1 replaced by a camera at [0.4, -0.32, 0.3] looking at [0.1, 0.02, 0.02]" in table


def test_a_row_names_its_variant_and_online_depth(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    from deploy.evaluation_params import EvaluateParams
    from pipeline.stats import split_row
    from stages.evaluate import row_title, run

    assert split_row("ours") == ("ours", None) and split_row("ours@sensor") == ("ours", "sensor")
    assert row_title("dp_rgb") == "DP (RGB)" and row_title("ours@sensor") == "Ours, online depth: sensor"
    from ocra_policy.random_export import write_random_policy

    write_random_policy(tmp_path / "models" / "ours", unet_dims=(16, 32), feature_dim=32, horizon=8,
                        n_action_steps=4, num_inference_steps=3)
    with pytest.raises(ValueError, match="online depth 'vggt' is not one of stereo, sensor"):
        run("stack", EvaluateParams(trials=1), ["ours@vggt"], models=tmp_path / "models",
            metrics_file=tmp_path / "m.json", reports=tmp_path / "r" / "stack")
    with pytest.raises(FileNotFoundError, match="no frozen policy for variant 'dp_rgb'"):
        run("stack", EvaluateParams(trials=1), ["dp_rgb@sensor"], models=tmp_path / "models",
            metrics_file=tmp_path / "m.json", reports=tmp_path / "r" / "stack")


def test_trial_seeds_never_overlap_demonstrations():
    from deploy.evaluation_params import EvaluateParams

    with pytest.raises(ValueError, match="overlap the demonstration seeds 0..11 of stack"):
        EvaluateParams(seed_offset={"val": 5, "test": 200_000}).trial_seeds(0, {"stack": range(0, 12)}, "val")


def test_the_splits_are_disjoint_from_each_other_and_from_every_tasks_demonstrations(monkeypatch):
    monkeypatch.chdir(ROOT)
    from deploy.evaluation_params import EvaluateParams
    from pipeline.tasks import load_tasks
    from stages.evaluate import demonstration_seeds, output_folder, trial_seeds

    p = EvaluateParams()
    assert p.split == "test" and p.trials == 20
    val, test = trial_seeds("stack", p, "val"), trial_seeds("stack", p)
    assert val == list(range(100_000, 100_020))  # the seeds every default so far was chosen on
    assert test == list(range(200_000, 200_020)) and not set(val) & set(test)
    demos = set().union(*demonstration_seeds(load_tasks()).values())
    for task in load_tasks():
        assert not (set(trial_seeds(task, p, "val")) | set(trial_seeds(task, p, "test"))) & demos
    with pytest.raises(ValueError, match="the test seeds 100010..100029 overlap the val seeds 100000..100019"):
        EvaluateParams(seed_offset={"val": 100_000, "test": 100_010}).trial_seeds(0, {})
    # another task's demonstrations count too
    with pytest.raises(ValueError, match="of tasks.other"):
        p.trial_seeds(0, {"tasks.stack": range(0, 12), "tasks.other": range(200_010, 200_030)})
    with pytest.raises(ValueError, match="split"):
        EvaluateParams(split="train")
    with pytest.raises(ValueError, match="one offset per split"):
        EvaluateParams(seed_offset={"val": 1})
    assert output_folder("test", p) == "evaluate" and output_folder("val", p) == "evaluate_val"


def test_a_recorded_task_is_reported_as_skipped(tmp_path, monkeypatch):
    from stages.evaluate import run

    rec = tmp_path / "recordings" / "my_pour"
    (rec / "episodes").mkdir(parents=True)
    (tmp_path / "params.yaml").write_text(f"tasks:\n  my_pour: {{source: {rec}}}\n")
    monkeypatch.chdir(tmp_path)
    metrics = run("my_pour")
    saved = json.loads((tmp_path / "metrics" / "evaluate" / "my_pour.json").read_text())
    assert saved == metrics and set(saved) == {"skipped"}
    assert "recordings" in saved["skipped"] and "simulated world" in saved["skipped"]
    assert (tmp_path / "reports" / "evaluate" / "my_pour").is_dir()  # the stage's output folder
    assert "Skipped:" in (tmp_path / "reports" / "evaluate" / "my_pour.md").read_text()


def test_parallel_trials_give_the_same_results_as_sequential_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    from ocra_policy.random_export import write_random_policy
    from deploy.evaluation_params import EvaluateParams
    from sim.config import SimConfig
    from stages.evaluate import run

    write_random_policy(tmp_path / "models" / "ours", unet_dims=(16, 32), feature_dim=32, horizon=8,
                        n_action_steps=4, num_inference_steps=3)
    out = {}
    for workers in (1, 2):
        params = EvaluateParams(trials=2, max_trial_s=2.0, variants=["ours"], video=False, workers=workers)
        reports = tmp_path / f"reports{workers}" / "stack"
        run("stack", params, ["ours"], models=tmp_path / "models", metrics_file=tmp_path / f"m{workers}.json",
            reports=reports, sim_cfg=SimConfig(distractors=(2, 2)))
        trials = json.loads((reports / "ours" / "trials.json").read_text())
        out[workers] = [(t["seed"], t["outcome"], t["reason"], t["steps"]) for t in trials]
    assert out[1] == out[2] and [s for s, *_ in out[1]] == sorted({s for s, *_ in out[1]})
