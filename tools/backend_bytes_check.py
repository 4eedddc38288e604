"""Do the per-episode stages give the same bytes on another executor backend? (issue 17)

    python tools/backend_bytes_check.py --task stack --backend ray

Copies the code, params and the task's recorded episodes (data/raw/<task>) from this checkout
into a temporary folder, sets `executor.backend` there, runs every per-episode stage of the
task in order (`python -m stages.<stage> --task <task>`, each reading the previous one's
folder in the copy), and compares every file of each stage folder, and its metrics file but
for timings, with this checkout's, which `dvc repro` made with the local backend. Prints one line per stage and
a JSON summary; exits 1 when any file differs or is missing on either side.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import typer
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from ocra.bench.scale import MODELS, PER_EPISODE, copy_code  # noqa: E402 (the checkout's own code)


# metrics files of the stages that don't write metrics/<stage>/<task>.json
METRICS = {"tactile_flow": "metrics/tactile/flow_{task}.json", "tactile_forces": "metrics/tactile/forces_{task}.json"}
TIMINGS = {"ms_per_pad_frame", "seconds"}  # wall-clock figures in a metrics file: not compared


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _copy_repo(dest: Path, task: str, backend: str) -> None:
    copy_code(dest)
    raw = ROOT / "data" / "raw" / task
    if not raw.is_dir():
        raise SystemExit(f"{raw}: missing; run `dvc repro simulate@{task}` (or the whole `dvc repro`) first")
    shutil.copytree(raw, dest / "data" / "raw" / task)
    for model in MODELS.values():
        if (ROOT / model).is_dir():
            shutil.copytree(ROOT / model, dest / model)
    params = yaml.safe_load((dest / "params.yaml").read_text())
    params["executor"]["backend"] = backend
    (dest / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def compare_stage(repo: Path, stage: str, task: str) -> dict:
    ours, theirs = ROOT / "data" / stage / task, repo / "data" / stage / task
    if not ours.is_dir():
        raise SystemExit(f"{ours}: missing; run `dvc repro {stage}@{task}` first (the local backend's bytes)")
    a, b = _files(ours), _files(theirs)
    differ = sorted(k for k in a.keys() & b.keys() if a[k] != b[k])
    only = sorted(a.keys() ^ b.keys())
    metrics = METRICS.get(stage, "metrics/{stage}/{task}.json").format(stage=stage, task=task)
    a_m, b_m = (json.loads((r / metrics).read_text()) for r in (ROOT, repo))
    same_metrics = ({k: v for k, v in a_m.items() if k not in TIMINGS}
                    == {k: v for k, v in b_m.items() if k not in TIMINGS})
    return {"files": len(a), "differ": differ, "only_one_side": only, "same_metrics": same_metrics}


def main(task: str = "stack", backend: str = "ray", stages: str = ",".join(PER_EPISODE)) -> None:
    names = [s for s in stages.split(",") if s]
    unknown = [s for s in names if s not in PER_EPISODE]
    if unknown:
        raise SystemExit(f"unknown per-episode stage(s) {unknown}; known: {PER_EPISODE}")
    report: dict = {"task": task, "backend": backend, "stages": {}}
    with tempfile.TemporaryDirectory(prefix="ocra-backend-") as tmp:
        repo = Path(tmp)
        _copy_repo(repo, task, backend)
        env = dict(os.environ, PYTHONPATH=str(repo), OCRA_QUIET="1")
        for stage in names:
            t0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-m", f"stages.{stage}", "--task", task], cwd=repo, env=env,
                                 capture_output=True, text=True, check=False)
            if res.returncode != 0:
                raise SystemExit(f"stages.{stage} failed on the {backend} backend:\n{res.stderr[-3000:]}")
            row = {**compare_stage(repo, stage, task), "seconds": round(time.perf_counter() - t0, 1)}
            report["stages"][stage] = row
            same = not row["differ"] and not row["only_one_side"] and row["same_metrics"]
            print(f"{stage}: {row['files']} files, {'the same bytes' if same else 'DIFFERENT'}"
                  f" ({len(row['differ'])} differ, {len(row['only_one_side'])} on one side only,"
                  f" metrics {'equal' if row['same_metrics'] else 'differ'}); {row['seconds']} s", flush=True)
    report["same"] = all(not r["differ"] and not r["only_one_side"] and r["same_metrics"]
                         for r in report["stages"].values())
    print(json.dumps(report, indent=1))
    raise SystemExit(0 if report["same"] else 1)


if __name__ == "__main__":
    typer.run(main)
