"""DVC stage `export` (foreach task): freeze every trained variant for deployment.

    python -m stages.export --task stack

models/<task>/train/<variant>/ -> models/<task>/frozen/<variant>/ {config.json,
model.safetensors (EMA weights unless export.use_ema is false), normalizer.safetensors,
encoder.pt2 + denoiser.pt2 + programs.json (the torch.export programs deploy runs), manifest.json
(with the programs' sizes and hashes and their largest action difference from the eager policy)}.
Deploy loads one with `deploy.policy_files.load_frozen(path)` (ocra_policy.load_frozen_policy: no
training code, no diffusers); `ocra_policy.load_policy(path)` loads the eager policy.
"""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.tasks import frozen_dir, train_dir

STAGE = "export"


def run(task: str, trained: Path, out_dir: Path, params=None, variants: list[str] | None = None) -> list[Path]:
    from ocra_train.export import export_policy

    params = params if params is not None else load_section(STAGE)
    names = variants or load_section("train").variants_for(task)
    missing = [n for n in names if not (Path(trained) / n / "summary.json").is_file()]
    if missing:
        raise FileNotFoundError(f"{trained}: variants {missing} are not trained (run `python -m stages.train --task {task}`)")
    out = []
    with store.atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        for name in names:
            manifest = store.make_manifest(STAGE, params, {"run": Path(trained) / name})
            out.append(export_policy(Path(trained) / name, tmp / name, params.use_ema, manifest))
    return [Path(out_dir) / p.name for p in out]


def main(task: str = typer.Option(..., help="task name from params.yaml")) -> None:
    try:
        paths = run(task, train_dir(task), frozen_dir(task))
    except (ParamsError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"error: {e}") from None
    print(f"exported {', '.join(str(p) for p in paths)}", file=sys.stderr)


if __name__ == "__main__":
    typer.run(main)
