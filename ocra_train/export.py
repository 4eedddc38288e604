"""Frozen export of a trained policy: copy a finished run's inference files, freeze its networks
into `torch.export` programs, and check that both load and agree.

The export folder's layout: the eager policy's files (ocra_policy.load: config.json,
model.safetensors, normalizer.safetensors; no pickles) and the frozen programs deploy runs
(ocra_policy.frozen: encoder.pt2, denoiser.pt2, programs.json; written and checked against the
eager policy's actions by ocra_policy.freeze).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from pipeline import store
from ocra_policy.config import CONFIG_NAME
from ocra_policy.freeze import freeze_policy
from ocra_policy.frozen import export_bytes
from ocra_policy.load import load_policy
from ocra_policy.weights import EMA_NAME, NORMALIZER_NAME, WEIGHTS_NAME


def export_policy(train_dir: str | Path, out_dir: str | Path, use_ema: bool = True, manifest: dict | None = None) -> Path:
    """Copy a finished training run's inference files into `out_dir` (atomically), freeze the
    programs, and check that they load and give the eager policy's actions."""
    train_dir, out_dir = Path(train_dir), Path(out_dir)
    src = train_dir / (EMA_NAME if use_ema else WEIGHTS_NAME)
    for need in (train_dir / CONFIG_NAME, src, train_dir / NORMALIZER_NAME):
        if not need.is_file():
            raise FileNotFoundError(f"{need}: missing; the training run is not finished (run the train stage)")
    with store.atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        shutil.copyfile(train_dir / CONFIG_NAME, tmp / CONFIG_NAME)
        shutil.copyfile(src, tmp / WEIGHTS_NAME)
        shutil.copyfile(train_dir / NORMALIZER_NAME, tmp / NORMALIZER_NAME)
        # never publish an export that does not load, or whose programs disagree with it
        info = freeze_policy(load_policy(tmp), tmp)
        if manifest is not None:
            frozen = {name: {k: p[k] for k in ("file", "bytes", "sha256")} for name, p in info["programs"].items()}
            manifest = {**manifest, "frozen": {"programs": frozen, **export_bytes(tmp), "torch": info["torch"],
                                               "max_abs_action_diff": info["check"]["max_abs_action_diff"]}}
            (tmp / store.MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    return out_dir
