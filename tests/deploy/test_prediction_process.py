"""The prediction process: the same actions as the loop's own policy, bit for bit, and a child
that fails or dies is named, never waited on forever."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch

from deploy.config import HorizonParams
from deploy.control import ObjectToGripper
from deploy.planner import ChunkPlanner
from deploy.policy_files import load_frozen
from deploy.prediction_process import (
    PredictionProcess,
    PredictionProcessError,
    prediction_process,
)
from ocra_policy.freeze import example_window
from ocra_policy.random_export import write_random_policy

TINY = dict(unet_dims=(16, 32), feature_dim=32, horizon=8, n_action_steps=4, num_inference_steps=4)


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    return write_random_policy(tmp_path_factory.mktemp("export") / "ours_wo_tactile", seed=3,
                               variant="ours_wo_tactile", **TINY)


def test_the_child_predicts_what_the_loop_would(export):
    torch.set_num_threads(1)
    for eager in (False, True):
        policy = load_frozen(export, eager=eager)
        worker = prediction_process(policy)
        assert worker is prediction_process(policy)  # one child per export and runtime, kept
        for seed in (0, 7):
            window = example_window(policy.config, policy.normalizer, seed=21 + seed)
            worker.submit(window, seed)
            actions, compute_ms = worker.result()
            np.testing.assert_array_equal(actions, policy.predict(window, seed=seed))
            assert compute_ms > 0


def test_the_planner_runs_its_background_predictions_in_the_child(export):
    policy = load_frozen(export)
    o2g = ObjectToGripper(np.eye(4))
    o2g.record_grasp(np.eye(4), np.eye(4))
    chunks = {}
    for worker in ("process", "thread"):
        planner = ChunkPlanner(policy, o2g, HorizonParams(replan_lead_steps=1, prediction_worker=worker),
                               rate_hz=10.0, data_fps=20.0, seed=5)
        assert (planner._child is not None) == (worker == "process")
        targets = []
        try:
            for step in range(10):
                planner.step = step
                window = example_window(policy.config, policy.normalizer, seed=step)
                planner.push({k: v[-1] for k, v in window.items()}, np.eye(4))
                targets.append(planner.next_target())
        finally:
            planner.close()
        assert len(planner.policy_ms) >= 3  # the first chunk, then the background ones
        chunks[worker] = np.array([[*t.T_base_tcp.ravel(), t.grip_force_n] for t in targets])
    np.testing.assert_array_equal(chunks["process"], chunks["thread"])


def test_an_export_the_child_cannot_load_is_named(export, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(export, broken)
    (broken / "denoiser.pt2").write_bytes(b"not a program")
    with pytest.raises(PredictionProcessError, match="broken"):
        PredictionProcess(broken)


def test_a_child_that_dies_mid_prediction_is_named(export):
    policy = load_frozen(export)
    worker = PredictionProcess(export)
    try:
        worker._proc.kill()
        worker._proc.join()
        with pytest.raises(PredictionProcessError, match="died"):
            worker.submit(example_window(policy.config, policy.normalizer, seed=1), 0)
            worker.result()
    finally:
        worker.close()
