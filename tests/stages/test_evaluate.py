"""The evaluate stage on one short trial of a tiny, randomly initialised exported policy."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_evaluate_writes_metrics_videos_and_table(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # tasks and params from the project's params.yaml
    from deploy.bench import write_random_policy
    from deploy.config import EvaluateParams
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
    assert m == metrics and set(m["ours"]) == set(OUTCOMES) | {"trials"}
    assert m["ours"]["trials"] == 1 and sum(m["ours"][k] for k in OUTCOMES) == pytest.approx(1.0)
    video = reports / "ours" / "trial_00.mp4"
    assert video.is_file() and probe_frame_count(video) > 15
    trials = json.loads((reports / "ours" / "trials.json").read_text())
    assert trials[0]["reason"] and trials[0]["seed"] >= params.seed_offset  # disjoint from the demos
    table = (tmp_path / "reports" / "stack.md").read_text()
    assert "| Method | Success | Proc. Fail. | Out. Fail. |" in table and "| Ours |" in table


def test_trial_seeds_never_overlap_demonstrations():
    from deploy.config import EvaluateParams

    with pytest.raises(ValueError, match="overlaps"):
        EvaluateParams(seed_offset=5).trial_seeds(0, 12)


def test_parallel_trials_give_the_same_results_as_sequential_ones(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    from deploy.bench import write_random_policy
    from deploy.config import EvaluateParams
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
