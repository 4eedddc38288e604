"""The frozen export: torch.export programs + plain-torch DDIM give the eager policy's actions,
in a fresh process that never imports training code or diffusers; loading refuses missing,
corrupt and pickle-carrying program files."""

from __future__ import annotations

import io
import json
import pickle
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from ocra_policy.freeze import example_window
from ocra_policy.frozen import PROGRAMS_NAME, load_frozen_policy
from ocra_policy.load import load_policy
from ocra_policy.models.tactile_vit import TactileViTConfig
from ocra_policy.program_archive import sha256
from ocra_policy.random_export import write_random_policy

torch.set_num_threads(1)
REPO = Path(__file__).resolve().parents[2]
TINY = dict(unet_dims=(16, 32), feature_dim=32, horizon=8, n_action_steps=4, num_inference_steps=4)
TINY_VIT = TactileViTConfig(image_size=16, patch_size=8, embed_dim=32, depth=1, num_heads=2, decoder_dim=16,
                            decoder_depth=1, decoder_heads=2).to_dict()
# every variant kind deploy runs: object cloud + tactile ViT + ResFiLM, without touch, RGB, scene cloud
VARIANTS = {
    "ours": dict(tactile="pretrained", tactile_vit=TINY_VIT),
    # the 4 x 4 grid of token means (policy.tactile_pooling), on a ViT with a 4 x 4 token grid
    "ours_grid4": dict(tactile="pretrained", tactile_pooling="grid4", tactile_vit={**TINY_VIT, "image_size": 32}),
    # the pads' imprint spreads beside their totals (policy.tactile_imprint)
    "ours_imprint": dict(tactile="pretrained", tactile_imprint=True, tactile_vit=TINY_VIT),
    "ours_wo_tactile": dict(),
    "dp_rgb": dict(obs="rgb", image_size=32, rgb_crop=28, rgb_width=4),
    "dp_wo_oc": dict(obs="scene_cloud", prediction_type="epsilon"),
}
SEEDS = (0, 7)


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    root = tmp_path_factory.mktemp("frozen")
    return {name: write_random_policy(root / name, seed=3, variant=name, **TINY, **kw) for name, kw in VARIANTS.items()}


def _windows(policy) -> dict[str, dict]:
    """An unbatched window with more points than the encoder takes, one with fewer, a batch of 3."""
    c = policy.config
    return {"more": example_window(c, policy.normalizer, seed=21),
            "fewer": example_window(c, policy.normalizer, seed=22, n_points=c.n_points // 3, field_hw=(12, 20)),
            "batch": example_window(c, policy.normalizer, seed=23, batch=3)}


def test_frozen_programs_match_the_eager_policy_in_a_fresh_process(exports, tmp_path):
    expected = {}
    for name, path in exports.items():
        eager = load_policy(path)
        for kind, window in _windows(eager).items():
            np.savez(tmp_path / f"{name}_{kind}.npz", **window)
            for seed in SEEDS:
                expected[f"{name}_{kind}_{seed}"] = eager.predict(window, seed=seed)
    script = textwrap.dedent(f"""
        import json, sys
        import numpy as np, torch
        torch.set_num_threads(1)
        from ocra_policy.frozen import load_frozen_policy
        exports, out = {json.dumps({k: str(v) for k, v in exports.items()})}, {{}}
        for name, path in exports.items():
            policy = load_frozen_policy(path)
            for kind in ("more", "fewer", "batch"):
                window = dict(np.load({str(tmp_path)!r} + f"/{{name}}_{{kind}}.npz", allow_pickle=False))
                for seed in {SEEDS!r}:
                    out[f"{{name}}_{{kind}}_{{seed}}"] = policy.predict(window, seed=seed)
        np.savez({str(tmp_path / "frozen.npz")!r}, **out)
        banned = ("ocra_train", "diffusers", "ocra_policy.policy")
        print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in banned or m in banned)))
    """)
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []  # no training code, no diffusers, no model class
    got = dict(np.load(tmp_path / "frozen.npz"))
    assert got.keys() == expected.keys()
    for key, want in expected.items():
        assert got[key].shape == want.shape and got[key].dtype == np.float32, key
        np.testing.assert_allclose(got[key], want, rtol=0, atol=1e-6, err_msg=key)
    assert expected["ours_batch_0"].shape == (3, 4, 10) and expected["ours_more_0"].shape == (4, 10)
    assert not np.allclose(expected["ours_more_0"], expected["ours_more_7"])  # the seed matters


def test_both_runtimes_call_the_pause_point_before_every_network_call(exports):
    # deploy's planner pauses a background prediction there while a control step runs
    path = exports["ours"]
    for policy in (load_frozen_policy(path), load_policy(path)):
        window, calls = example_window(policy.config, policy.normalizer, seed=21), []
        paused = policy.predict(window, seed=7, pause_point=lambda: calls.append(1))
        assert len(calls) == 1 + policy.config.num_inference_steps  # the encoder, each denoising step
        np.testing.assert_array_equal(paused, policy.predict(window, seed=7))


def test_the_export_records_its_programs_and_its_check(exports):
    for name, path in exports.items():
        info = json.loads((path / PROGRAMS_NAME).read_text())
        assert info["torch"] == torch.__version__ and info["batch"][0] == 1
        for prog in info["programs"].values():
            data = (path / prog["file"]).read_bytes()
            assert prog["bytes"] == len(data) and prog["sha256"] == sha256(data)
            zf = zipfile.ZipFile(io.BytesIO(data))
            graph = zf.read(next(n for n in zf.namelist() if n.endswith("models/model.json")))
            assert b"stack_trace" not in graph and str(REPO).encode() not in graph  # nothing of this checkout
        assert info["check"]["max_abs_action_diff"] <= info["check"]["tolerance"] == 1e-5, name
    enc = json.loads((exports["ours"] / PROGRAMS_NAME).read_text())["programs"]["encoder"]["inputs"]
    assert enc["tactile.vit_input"]["shape"] == ["B", 1, 2, 3, 16, 16]  # the ViT's grid, whatever the pad size
    assert enc["observation.point_cloud"]["shape"] == ["B", 2, 128, 4]


def test_freezing_the_same_weights_writes_the_same_files(exports, tmp_path):
    again = write_random_policy(tmp_path / "again", seed=3, variant="ours_wo_tactile", **TINY)
    for name in ("encoder.pt2", "denoiser.pt2"):
        assert (again / name).read_bytes() == (exports["ours_wo_tactile"] / name).read_bytes(), name


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _set_program(folder: Path, name: str, data: bytes) -> None:
    """Replace a program file and record its hash, as someone rewriting both files would."""
    (folder / f"{name}.pt2").write_bytes(data)
    info = json.loads((folder / PROGRAMS_NAME).read_text())
    info["programs"][name]["sha256"] = sha256(data)
    (folder / PROGRAMS_NAME).write_text(json.dumps(info))


def test_missing_or_corrupt_programs_fail_naming_the_file(exports, tmp_path):
    src = exports["ours_wo_tactile"]
    d = _copy(src, tmp_path / "a")
    (d / "encoder.pt2").unlink()
    with pytest.raises(FileNotFoundError, match=r"encoder\.pt2: missing frozen program"):
        load_frozen_policy(d)
    d = _copy(src, tmp_path / "b")
    (d / PROGRAMS_NAME).unlink()
    with pytest.raises(FileNotFoundError, match=r"programs\.json: missing.*re-run the export stage"):
        load_frozen_policy(d)
    d = _copy(src, tmp_path / "c")
    data = (d / "denoiser.pt2").read_bytes()
    (d / "denoiser.pt2").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"denoiser\.pt2: corrupt or replaced"):
        load_frozen_policy(d)
    _set_program(d, "denoiser", data[: len(data) // 2])  # truncated, with a matching hash
    with pytest.raises(ValueError, match=r"denoiser\.pt2: not a torch.export program archive"):
        load_frozen_policy(d)
    _set_program(d, "denoiser", (src / "encoder.pt2").read_bytes())  # the wrong program
    with pytest.raises(ValueError, match=r"denoiser\.pt2: its inputs .* are not the expected"):
        load_frozen_policy(d)


def _with_entry_changed(data: bytes, table: str, change) -> bytes:
    src, out = zipfile.ZipFile(io.BytesIO(data)), io.BytesIO()
    with zipfile.ZipFile(out, "w") as dst:
        for item in src.infolist():
            body = src.read(item.filename)
            if item.filename.endswith(table):
                cfg = json.loads(body)
                change(cfg["config"][next(iter(cfg["config"]))])
                body = json.dumps(cfg).encode()
            dst.writestr(item.filename, body)
    return out.getvalue()


def test_loading_never_unpickles(exports, tmp_path, monkeypatch):
    src = exports["ours"]

    def refuse(*a, **k):
        raise AssertionError("unpickling is forbidden")

    with monkeypatch.context() as m:
        for mod, fn in ((torch, "load"), (pickle, "load"), (pickle, "loads"), (torch._C, "_pickle_load_obj")):
            m.setattr(mod, fn, refuse)
        load_frozen_policy(src)  # json, safetensors and raw tensors only
    d = _copy(src, tmp_path / "pickled")
    data = (src / "denoiser.pt2").read_bytes()
    _set_program(d, "denoiser", _with_entry_changed(data, "model_weights_config.json", lambda e: e.update(use_pickle=True)))
    with pytest.raises(ValueError, match=r"denoiser\.pt2: entry .* is pickled"):
        load_frozen_policy(d)
    # a program saved the plain torch way carries pickled sample inputs: refused
    policy = load_policy(src)
    noisy, t = torch.zeros(2, 8, 10), torch.zeros(2, dtype=torch.long)
    cond = torch.zeros(2, policy.unet.down[0][0].cond_encoder[1].in_features - policy.config.step_embed_dim)
    with torch.no_grad():
        program = torch.export.export(policy.unet, (noisy, t, cond), strict=False)
    buf = io.BytesIO()
    torch.export.save(program, buf)
    _set_program(d, "denoiser", buf.getvalue())
    with pytest.raises(ValueError, match=r"denoiser\.pt2: carries pickled sample inputs"):
        load_frozen_policy(d)


def test_a_program_that_disagrees_with_the_eager_policy_is_not_exported(exports, tmp_path, monkeypatch):
    import ocra_policy.freeze as freeze

    src = exports["ours_wo_tactile"]
    d = tmp_path / "f"
    d.mkdir()
    for name in ("config.json", "model.safetensors", "normalizer.safetensors"):
        shutil.copyfile(src / name, d / name)
    other = load_policy(write_random_policy(tmp_path / "other", seed=4, programs=False, **TINY))
    real = freeze.trace_programs
    monkeypatch.setattr(freeze, "trace_programs", lambda policy: real(other))  # another policy's weights
    with pytest.raises(ValueError, match="differ from the eager policy's"):
        freeze.freeze_policy(load_policy(d), d)


@pytest.mark.parametrize("schedule", ["squaredcos_cap_v2", "linear", "scaled_linear"])
@pytest.mark.parametrize("prediction_type,clip,steps", [("sample", True, 10), ("epsilon", True, 7), ("epsilon", False, 100)])
def test_ddim_matches_the_diffusers_scheduler_of_the_eager_policy(schedule, prediction_type, clip, steps):
    from ocra_policy.config import PolicyConfig
    from ocra_policy.ddim import DDIMSampler
    from ocra_policy.policy import make_scheduler

    cfg = PolicyConfig(beta_schedule=schedule, prediction_type=prediction_type, clip_sample=clip, num_inference_steps=steps)
    ours, theirs = DDIMSampler(cfg), make_scheduler(cfg)
    theirs.set_timesteps(steps)
    assert torch.equal(ours.timesteps, theirs.timesteps)
    assert torch.equal(ours.alphas_cumprod, theirs.alphas_cumprod)
    gen = torch.Generator().manual_seed(1)
    x_ours = x_theirs = torch.randn(3, 16, 10, generator=gen)
    for t in ours.timesteps:
        out = 1.5 * torch.randn(3, 16, 10, generator=gen)  # a model output, beyond the clip range at times
        x_ours, x_theirs = ours.step(out, t, x_ours), theirs.step(out, t, x_theirs).prev_sample
        torch.testing.assert_close(x_ours, x_theirs, rtol=0, atol=0)
    with pytest.raises(ValueError, match="beta_schedule 'sigmoid'"):
        DDIMSampler(PolicyConfig(beta_schedule="sigmoid"))
