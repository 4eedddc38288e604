"""DVC stage `tactile_pretrain`: MAE-pretrain the ViT tactile encoder on the corpus, then probe it.

    python -m stages.tactile_pretrain

Output models/tactile_encoder/ (config.json + model.safetensors, loadable with
`TactileViT.from_pretrained`). Resumable: checkpoints go to data/tactile_pretrain/checkpoint
(kept between runs; a checkpoint made with other params or another corpus is ignored).
Metrics metrics/tactile/pretrain.json: probe_accuracy_pretrained / _scratch (6 contact
classes), probe_hexoct_accuracy_*, probe_normal_force_r2_* / _err_pct_*, images_per_s.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section

STAGE = "tactile_pretrain"
CORPUS = Path("data") / "tactile_corpus" / "corpus.zarr"
OUT = Path("models") / "tactile_encoder"
CHECKPOINT = Path("data") / "tactile_pretrain" / "checkpoint"
METRICS = Path("metrics") / "tactile" / "pretrain.json"


def run(corpus: Path = CORPUS, out: Path = OUT, checkpoint: Path | None = CHECKPOINT, params=None) -> dict:
    from ocra_train.tactile_pretrain import pretrain, probe_report
    from pipeline.tactile.config import TactilePretrainParams

    p: TactilePretrainParams = params or load_section(STAGE)
    t0 = time.perf_counter()
    corpus_manifest = store.read_manifest(corpus) or {}
    key = store.hash_params({"params": dataclasses.asdict(p), "corpus": corpus_manifest.get("params_hash")})
    model, stats = pretrain(p, corpus, checkpoint, key)
    metrics = dict(stats)
    metrics.update(probe_report(model, p, corpus))
    metrics["seconds"] = time.perf_counter() - t0
    with store.atomic_path(out) as tmp:
        model.save_pretrained(tmp)
        manifest = store.make_manifest(STAGE, dataclasses.asdict(p), {})
        manifest["corpus_params_hash"] = corpus_manifest.get("params_hash")
        (tmp / store.MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    return metrics


def main() -> None:
    try:
        metrics = run(CORPUS, OUT, CHECKPOINT, load_section(STAGE))
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(METRICS, metrics)
    ips = metrics["images_per_s"]  # None: resumed from a finished checkpoint that kept no timing
    print(f"{OUT}: probe accuracy {metrics['probe_accuracy_pretrained']:.3f} pretrained vs "
          f"{metrics['probe_accuracy_scratch']:.3f} scratch; "
          + (f"{ips:.0f} images/s" if ips is not None else "no steps timed (resumed)"), file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
