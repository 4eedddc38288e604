"""Frozen export of a trained policy: copy a finished run's inference files and check they load.

The export folder's layout and the loader are ocra_policy.load's (config.json,
model.safetensors, normalizer.safetensors; no pickles).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from pipeline import store
from ocra_policy.config import CONFIG_NAME
from ocra_policy.load import load_policy
from ocra_policy.weights import EMA_NAME, NORMALIZER_NAME, WEIGHTS_NAME


def export_policy(train_dir: str | Path, out_dir: str | Path, use_ema: bool = True, manifest: dict | None = None) -> Path:
    """Copy a finished training run's inference files into `out_dir` (atomically) and check they load."""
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
        if manifest is not None:
            import json

            (tmp / store.MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
        load_policy(tmp)  # never publish an export that does not load
    return out_dir
