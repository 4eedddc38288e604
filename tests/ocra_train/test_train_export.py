"""Training is deterministic and resumable; an export loads in a fresh process to the same actions."""

from __future__ import annotations

import dataclasses
import json
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from ocra_train.export import export_policy, load_policy
from ocra_policy.observation import ACTION
from ocra_train.synthetic import build_synthetic_dataset, tiny_policy_params, tiny_train_params, write_tiny_tactile_encoder
from ocra_train.train import train_variant
from ocra_train.windows import PolicyDataset

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("train")
    ds = build_synthetic_dataset(root, "toy", episodes=4, n_frames=16)
    enc = write_tiny_tactile_encoder(root / "tactile_encoder")
    policy, train = tiny_policy_params(enc), tiny_train_params(steps=20)
    summary = train_variant(ds, root / "run_a", policy, train, "toy", "ours")
    return root, ds, policy, train, summary


def _same_weights(a: Path, b: Path) -> None:
    wa, wb = load_file(str(a)), load_file(str(b))
    assert wa.keys() == wb.keys()
    for k in wa:
        assert torch.equal(wa[k], wb[k]), k


def test_training_writes_run_files_and_is_deterministic(trained):
    root, ds, policy, train, summary = trained
    run = root / "run_a"
    for name in ("config.json", "model.safetensors", "ema.safetensors", "normalizer.safetensors", "loss.csv", "loss.png", "summary.json"):
        assert (run / name).is_file(), name
    assert not (run / "checkpoint").exists()
    assert summary["steps"] == 20 and summary["train_wall_s"] > 0 and len(summary["train_loss"]) == 4
    assert (run / "loss.csv").read_text().splitlines()[0] == "step,train_loss,val_loss"
    again = train_variant(ds, root / "run_b", policy, train, "toy", "ours")
    assert again["train_loss"] == summary["train_loss"]
    _same_weights(run / "ema.safetensors", root / "run_b" / "ema.safetensors")
    # a finished run with the same params is not trained twice
    (run / "checkpoint").mkdir()  # what a run of other params, interrupted in this folder, leaves
    (run / "checkpoint" / "state.json").write_text("{}")
    reused = train_variant(ds, run, policy, train, "toy", "ours")
    assert reused["run_hash"] == summary["run_hash"] and "train_wall_s" not in reused
    assert not (run / "checkpoint").exists()  # the folder is the finished run's bytes again
    # no timing in the run folder, so the same run makes the same bytes (DVC's hash)
    assert "train_wall_s" not in json.loads((run / "summary.json").read_text())


def test_a_new_pretrained_encoder_is_not_served_a_stale_run(trained):
    import dataclasses

    root, ds, policy, train, summary = trained
    import shutil

    other = write_tiny_tactile_encoder(root / "tactile_encoder_2", seed=7)
    shutil.copytree(root / "run_a", root / "run_enc")  # a finished run, as the train stage leaves it
    retrained = train_variant(ds, root / "run_enc", dataclasses.replace(policy, tactile_encoder=str(other)), train,
                              "toy", "ours")
    assert retrained["run_hash"] != summary["run_hash"]
    assert retrained["train_wall_s"] > 0  # trained again, not reused
    # a variant that does not load the encoder keeps its run whatever the encoder is
    from ocra_train.train import policy_config, run_hash, variant_policy
    from ocra_train.windows import open_dataset

    cfg = policy_config(variant_policy(policy, "ours_wo_pretrain"), open_dataset(ds)[1], "toy", "ours_wo_pretrain")
    assert run_hash(cfg, train, ds, policy.tactile_encoder) == run_hash(cfg, train, ds, other)


def test_a_killed_run_resumes_to_the_same_weights(trained, monkeypatch):
    import ocra_train.train as train_mod

    root, ds, policy, train, _ = trained
    real = train_mod.lr_factor

    def dying(step, *a):
        if step == 15:  # after the checkpoint at step 10
            raise KeyboardInterrupt
        return real(step, *a)

    monkeypatch.setattr(train_mod, "lr_factor", dying)
    with pytest.raises(KeyboardInterrupt):
        train_variant(ds, root / "run_c", policy, train, "toy", "ours")
    assert json.loads((root / "run_c" / "checkpoint" / "state.json").read_text())["step"] == 10
    monkeypatch.setattr(train_mod, "lr_factor", real)
    train_variant(ds, root / "run_c", policy, train, "toy", "ours")
    _same_weights(root / "run_a" / "ema.safetensors", root / "run_c" / "ema.safetensors")
    _same_weights(root / "run_a" / "model.safetensors", root / "run_c" / "model.safetensors")


def test_export_loads_in_a_fresh_process_with_identical_actions(trained, tmp_path):
    root, ds, *_ = trained
    out = export_policy(root / "run_a", tmp_path / "frozen", manifest={"stage": "export"})
    assert sorted(p.name for p in out.iterdir()) == ["config.json", "denoiser.pt2", "encoder.pt2", "manifest.json",
                                                     "model.safetensors", "normalizer.safetensors", "programs.json"]
    frozen = json.loads((out / "manifest.json").read_text())["frozen"]
    assert frozen["max_abs_action_diff"] <= 1e-5 and frozen["programs"]["encoder"]["bytes"] > 0
    assert frozen["folder_bytes"] > frozen["frozen_bytes"] > (out / "model.safetensors").stat().st_size // 2
    policy = load_policy(out)
    c = policy.config
    data = PolicyDataset(ds, "val", [*c.input_keys, ACTION], c.horizon, c.n_obs_steps, c.n_action_steps)
    obs = {k: v[0].numpy().astype(np.float32) for k, v in data.batch(torch.arange(1)).items() if k != ACTION}
    np.savez(tmp_path / "obs.npz", **obs)
    here = policy.predict(obs, seed=7)
    script = textwrap.dedent(f"""
        import numpy as np, torch
        torch.set_num_threads(1)
        import ocra_train
        from ocra_policy.frozen import load_frozen_policy
        obs = dict(np.load({str(tmp_path / 'obs.npz')!r}, allow_pickle=False))
        np.save({str(tmp_path / 'eager.npy')!r}, ocra_train.load_policy({str(out)!r}).predict(obs, seed=7))
        np.save({str(tmp_path / 'frozen.npy')!r}, load_frozen_policy({str(out)!r}).predict(obs, seed=7))
    """)
    subprocess.run([sys.executable, "-c", script], check=True, cwd=REPO, timeout=120)
    np.testing.assert_array_equal(here, np.load(tmp_path / "eager.npy"))
    # the frozen programs on a real dataset window (tactile ViT + ResFiLM): the eager actions
    np.testing.assert_allclose(np.load(tmp_path / "frozen.npy"), here, rtol=0, atol=1e-6)
    assert here.shape == (c.n_action_steps, 10) and c.uses_tactile


def test_loading_never_unpickles(trained, tmp_path, monkeypatch):
    root, *_ = trained
    out = export_policy(root / "run_a", tmp_path / "frozen")

    def refuse(*a, **k):
        raise AssertionError("unpickling is forbidden")

    monkeypatch.setattr(torch, "load", refuse)
    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    load_policy(out)  # safetensors + json only

    monkeypatch.undo()
    state = {k: v for k, v in load_file(str(out / "model.safetensors")).items()}
    disguised = tmp_path / "disguised"
    disguised.mkdir()
    for name in ("config.json", "normalizer.safetensors"):
        (disguised / name).write_bytes((out / name).read_bytes())
    torch.save(state, disguised / "model.safetensors")  # a pickle under the right name
    with pytest.raises(ValueError, match="pickled checkpoints are refused"):
        load_policy(disguised)
    (disguised / "model.safetensors").rename(disguised / "model.pt")
    with pytest.raises(FileNotFoundError, match="pickled checkpoints are refused"):
        load_policy(disguised)


def test_keyframes_and_the_imprint_train_a_different_deterministic_run(trained):
    root, ds, policy, train, summary = trained
    on_train = dataclasses.replace(train, keyframe_repeat={"default": 0, "toy": 2}, keyframe_quantile=0.5)
    on_policy = dataclasses.replace(policy, tactile_imprint={"default": False, "toy": True})
    runs = [train_variant(ds, root / f"run_kf_{i}", on_policy, on_train, "toy", "ours") for i in range(2)]
    assert runs[0]["keyframe_windows"] > 0 and runs[0]["run_hash"] != summary["run_hash"]
    assert runs[0]["train_loss"] == runs[1]["train_loss"]  # seeded like any run
    _same_weights(root / "run_kf_0" / "ema.safetensors", root / "run_kf_1" / "ema.safetensors")
    on_config, plain_config = (json.loads((root / r / "config.json").read_text()) for r in ("run_kf_0", "run_a"))
    assert on_config["tactile_imprint"] is True and "tactile_imprint" not in plain_config
