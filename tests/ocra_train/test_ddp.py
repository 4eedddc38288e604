"""Data-parallel training (torchrun, DDP over gloo): two real processes finish, write a loadable
export, resume a one-process checkpoint, and `train.nproc` launches torchrun from the stage."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from ocra_policy.observation import ACTION
from ocra_train.distributed import World, check_batch, rank_rows, step_seed, torchrun_command
from ocra_train.export import export_policy, load_policy
from ocra_train.synthetic import build_synthetic_dataset, tiny_policy_params, tiny_train_params, write_tiny_tactile_encoder
from ocra_train.train import policy_config, run_hash, train_variant, variant_policy
from ocra_train.windows import PolicyDataset, open_dataset

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[2]


def test_ranks_split_the_global_batch_and_keep_rank_zeros_seeds():
    rows = torch.arange(10, 26)
    halves = [rank_rows(rows, World(r, 2)) for r in range(2)]
    assert torch.equal(torch.cat([h for h, _ in halves]), rows) and [w for _, w in halves] == [1.0, 1.0]
    mine, weight = rank_rows(torch.arange(5), World(1, 2))  # 3 + 2 rows: weights 1.2 and 0.8
    assert torch.equal(mine, torch.tensor([3, 4])) and weight == pytest.approx(0.8)
    assert rank_rows(rows, World()) == (rows, 1.0)
    assert step_seed(3, 17, World(0, 4)) == 3 * 1_000_003 + 17  # one process's seed, as before DDP
    assert len({step_seed(3, s, World(r, 4)) for s in range(100) for r in range(4)}) == 400
    assert check_batch(64, World(1, 2)) == 32
    with pytest.raises(ValueError, match="train.batch_size: 30 .* 4 processes"):
        check_batch(30, World(0, 4))
    with pytest.raises(ValueError, match="batch_size: 30 must split evenly over nproc = 4"):
        tiny_train_params(batch_size=30, nproc=4)
    assert torchrun_command(2, "stages.train", ["--task", "x"])[1:6] == [
        "-m", "torch.distributed.run", "--standalone", "--nproc-per-node=2", "-m"]


def test_the_process_count_is_not_part_of_a_run(tmp_path):
    ds = build_synthetic_dataset(tmp_path, "toy", episodes=2, n_frames=12)
    policy = tiny_policy_params(write_tiny_tactile_encoder(tmp_path / "enc"))
    cfg = policy_config(variant_policy(policy, "ours"), open_dataset(ds)[1], "toy", "ours")
    one, two = tiny_train_params(), tiny_train_params(nproc=2)
    assert run_hash(cfg, one, ds, policy.tactile_encoder) == run_hash(cfg, two, ds, policy.tactile_encoder)


DDP_SCRIPT = """
import json, sys
from pathlib import Path
import torch
from ocra_train.distributed import world_from_env
from ocra_train.synthetic import tiny_policy_params, tiny_train_params
from ocra_train.train import train_variant
import stages.train as stage

root = Path(sys.argv[1])
world = world_from_env()
policy, train = tiny_policy_params(root / "enc"), tiny_train_params(steps=20)
# (a) resume the one-process checkpoint that the test left at step 10
resumed = train_variant(root / "ds.zarr", root / "run_resumed", policy, train, "toy", "ours")
# (b) the train stage's own path from scratch: every rank trains, rank 0 evaluates and writes
results = stage.run("toy", root / "ds.zarr", root / "stage", root / "metrics.json", root / "plots",
                    policy=policy, train=train)
(root / f"rank{world.rank}.json").write_text(json.dumps({"world": [world.rank, world.size],
    "resumed": resumed, "results": results, "threads": torch.get_num_threads()}))
"""


@pytest.fixture(scope="module")
def two_processes(tmp_path_factory):
    """A one-process run killed after its step-10 checkpoint, then two torchrun processes that
    resume it and run the train stage from scratch."""
    import ocra_train.train as train_mod

    root = tmp_path_factory.mktemp("ddp")
    build_synthetic_dataset(root, "toy", episodes=4, n_frames=16).rename(root / "ds.zarr")
    policy = tiny_policy_params(write_tiny_tactile_encoder(root / "enc"))
    train = tiny_train_params(steps=20)
    single = train_variant(root / "ds.zarr", root / "run_single", policy, train, "toy", "ours")
    real = train_mod.lr_factor

    def dying(step, *a):
        if step == 15:
            raise KeyboardInterrupt
        return real(step, *a)

    train_mod.lr_factor = dying
    try:
        with pytest.raises(KeyboardInterrupt):
            train_variant(root / "ds.zarr", root / "run_resumed", policy, train, "toy", "ours")
    finally:
        train_mod.lr_factor = real
    assert json.loads((root / "run_resumed" / "checkpoint" / "state.json").read_text())["step"] == 10
    (root / "ddp.py").write_text(textwrap.dedent(DDP_SCRIPT))
    env = {**os.environ, "PYTHONPATH": str(REPO), "OCRA_QUIET": "1", "PYTHONHASHSEED": "0"}
    env.pop("WORLD_SIZE", None)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node=2", str(root / "ddp.py"), str(root)]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    ranks = [json.loads((root / f"rank{r}.json").read_text()) for r in range(2)]
    return root, single, ranks


def test_two_processes_train_the_stage_and_write_a_loadable_export(two_processes, tmp_path):
    root, single, ranks = two_processes
    assert [r["world"] for r in ranks] == [[0, 2], [1, 2]]
    assert ranks[0]["threads"] == ranks[1]["threads"] == 1  # the train params' threads per rank
    assert ranks[1]["results"] == {}  # only rank 0 evaluates and writes metrics
    metrics = json.loads((root / "metrics.json").read_text())
    assert metrics == ranks[0]["results"] and metrics["ours"]["action_trans_err_mm"] > 0
    run = root / "stage" / "ours"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["processes"] == 2 and summary["steps"] == 20 and not (run / "checkpoint").exists()
    assert sorted(p.name for p in run.iterdir()) == ["config.json", "ema.safetensors", "loss.csv", "loss.png",
                                                     "model.safetensors", "normalizer.safetensors", "offline_eval.json",
                                                     "summary.json"]  # rank 0's files, no temporaries
    # the ranks agree on every logged (global-batch) loss: one optimisation, not two
    assert ranks[0]["resumed"]["train_loss"] == ranks[1]["resumed"]["train_loss"]
    # a different run than one process's (other noise per rank), but alike
    assert summary["train_loss"] != single["train_loss"]
    assert summary["final_train_loss"] == pytest.approx(single["final_train_loss"], rel=0.5)
    out = export_policy(run, tmp_path / "frozen")
    policy = load_policy(out)
    c = policy.config
    data = PolicyDataset(root / "ds.zarr", "val", [*c.input_keys, ACTION], c.horizon, c.n_obs_steps, c.n_action_steps)
    obs = {k: v[0].numpy().astype(np.float32) for k, v in data.batch(torch.arange(1)).items() if k != ACTION}
    actions = policy.predict(obs, seed=0)
    assert actions.shape == (c.n_action_steps, 10) and np.isfinite(actions).all()


def test_a_one_process_checkpoint_resumes_over_two(two_processes):
    root, single, ranks = two_processes
    resumed = json.loads((root / "run_resumed" / "summary.json").read_text())
    assert resumed["processes"] == 2 and resumed["steps"] == 20
    assert not (root / "run_resumed" / "checkpoint").exists()
    # steps 1-10 are the one-process run's (restored from its checkpoint), 11-20 the two processes'
    assert resumed["train_loss"][:2] == single["train_loss"][:2]
    assert resumed["val_loss"][0] == single["val_loss"][0]
    assert resumed["train_loss"][2:] != single["train_loss"][2:]
    assert [s for s, _ in resumed["train_loss"]] == [s for s, _ in single["train_loss"]]
    load_policy(root / "run_resumed")  # the run folder loads like one process's



@pytest.mark.slow
def test_train_nproc_makes_the_stage_launch_torchrun(tmp_path):
    """`train.nproc: 2` in params.yaml: `python -m stages.train` runs itself under torchrun."""
    import yaml

    ds = build_synthetic_dataset(tmp_path, "toy", episodes=4, n_frames=16)
    assert ds == tmp_path / "data" / "dataset" / "toy.zarr"
    enc = write_tiny_tactile_encoder(tmp_path / "models" / "tactile_encoder")
    policy = json.loads(json.dumps(dataclasses.asdict(tiny_policy_params(enc))))  # tuples as lists
    train = json.loads(json.dumps(dataclasses.asdict(tiny_train_params(steps=8, checkpoint_every=4))))
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"policy": policy, "train": {**train, "nproc": 2}}))
    env = {**os.environ, "PYTHONPATH": str(REPO), "OCRA_QUIET": "1", "PYTHONHASHSEED": "0"}
    env.pop("WORLD_SIZE", None)
    done = subprocess.run([sys.executable, "-m", "stages.train", "--task", "toy"], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "models" / "toy" / "train" / "ours" / "summary.json").read_text())
    assert summary["processes"] == 2 and summary["steps"] == 8
    assert json.loads((tmp_path / "metrics" / "train" / "toy.json").read_text())["ours"]["action_trans_err_mm"] > 0
