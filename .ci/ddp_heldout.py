"""Held-out error and wall time of one variant trained by one process and by N DDP processes.

    python .ci/ddp_heldout.py --task stack --variant ours --steps 300 --procs 2 --out /tmp/ddp

Both runs go through the train stage's own function (stages.train.run, with explicit folders,
so nothing under models/ or metrics/ is touched) with params.yaml's policy and train sections,
except steps and seed; the same total batch (train.batch_size) and seed. The N-process run is
this script under torchrun. Prints one JSON object: per run the offline held-out errors
(action_trans_err_mm, action_rot_err_deg, action_force_err_n), train_wall_s, and the ratios.
Run it under the heavy lock: `flock /work/heavy.lock python .ci/ddp_heldout.py ...`.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def train_once(task: str, variant: str, steps: int, seed: int, threads: int, run_dir: Path) -> dict:
    """The train stage on one variant, into run_dir (every rank calls it under torchrun)."""
    import stages.train as stage
    from pipeline.config import load_section
    from pipeline.tasks import dataset_path

    train = dataclasses.replace(load_section("train"), steps=steps, seed=seed, threads=threads)
    return stage.run(task, dataset_path(task), run_dir / "models", run_dir / "metrics.json", run_dir / "plots",
                     train=train, variants=[variant])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="stack")
    ap.add_argument("--variant", default="ours")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--procs", type=int, default=2, help="N; 1 = only the one-process run")
    ap.add_argument("--threads", type=int, default=0, help="torch threads per process (0: the cores / N)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)  # set when run by torchrun
    a = ap.parse_args()
    os.chdir(REPO)
    if a.worker:
        train_once(a.task, a.variant, a.steps, a.seed, a.threads, a.out / f"n{a.procs}")
        return
    runs = {}
    for n in sorted({1, a.procs}):
        run_dir = a.out / f"n{n}"
        if n == 1:
            metrics = train_once(a.task, a.variant, a.steps, a.seed, a.threads, run_dir)
        else:
            args = ["--task", a.task, "--variant", a.variant, "--steps", str(a.steps), "--seed", str(a.seed),
                    "--procs", str(n), "--threads", str(a.threads), "--out", str(a.out), "--worker"]
            cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", f"--nproc-per-node={n}",
                   str(Path(__file__).resolve()), *args]
            subprocess.run(cmd, check=True, env={**os.environ, "OCRA_QUIET": "1"})
            metrics = json.loads((run_dir / "metrics.json").read_text())
        runs[f"n{n}"] = metrics[a.variant]
    one, many = runs["n1"], runs[f"n{a.procs}"]
    ratios = {k: many[k] / one[k] for k in ("action_trans_err_mm", "action_rot_err_deg", "action_force_err_n")
              if one.get(k) and many.get(k) is not None}
    print(json.dumps({"task": a.task, "variant": a.variant, "steps": a.steps, "seed": a.seed, "nproc": a.procs,
                      "threads": a.threads, "load_average_1min": os.getloadavg()[0],
                      "runs": runs, f"error_ratio_n{a.procs}_over_n1": ratios,
                      "speedup": one["train_wall_s"] / many["train_wall_s"]}, indent=1))


if __name__ == "__main__":
    main()
