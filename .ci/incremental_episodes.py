#!/usr/bin/env python3
"""Measure what adding one demonstration costs the per-episode stages (docs/scale.md).

The repository copy and the timed `dvc repro` are ocra.bench.scale's (`ocra bench scale`, the
cost curve, uses the same); this script adds the N + 1 from-scratch run.

In a temporary copy of the repository with one small simulated task (`--episodes` Stack
episodes of `--duration` s), run simulate and the per-episode stages once; then add one
episode and re-run them (DVC keeps their `persist: true` outputs, the manifests skip what is
unchanged); then delete their outputs and re-run them from scratch at the new size. Prints JSON:
per-stage seconds of each run, how many episode artifacts each incremental run rewrote, and
incremental_fraction = incremental seconds / from-scratch seconds over the per-episode stages.

    python .ci/incremental_episodes.py --episodes 4 --json /tmp/incremental.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from ocra.bench.scale import clone_repo, episodes_rewritten, repro_stage, set_task_size  # noqa: E402

PER_EPISODE = ["depth", "masks", "clouds", "trajectories", "tactile_flow"]  # no shared model needed
TASK = "stack"


def _repro_each(repo: Path, stages: list[str], from_scratch: bool = False) -> dict[str, float]:
    return {stage: repro_stage(repo, stage, from_scratch, TASK) for stage in stages}


def measure(episodes: int, duration: float) -> dict:
    stages = ["simulate", *PER_EPISODE]
    with tempfile.TemporaryDirectory(prefix="ocra-incremental-") as tmp:
        repo = Path(tmp)
        clone_repo(repo, episodes, duration, stages, task=TASK)
        first = _repro_each(repo, stages)
        set_task_size(repo, episodes + 1, duration, task=TASK)
        since = time.time()
        added = _repro_each(repo, stages)
        rewritten = {s: episodes_rewritten(repo, s, since, TASK) for s in PER_EPISODE}
        scratch = _repro_each(repo, stages, from_scratch=True)
    inc = sum(added[s] for s in PER_EPISODE)
    full = sum(scratch[s] for s in PER_EPISODE)
    return {"task": TASK, "episodes": episodes, "added": 1, "duration_s": duration,
            "first_run_s": first, "add_one_s": added, "from_scratch_s": scratch,
            "episodes_rewritten": rewritten, "incremental_fraction": round(inc / full, 3),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--duration", type=float, default=2.0, help="seconds per simulated episode")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    args = ap.parse_args()
    fig = measure(args.episodes, args.duration)
    text = json.dumps(fig, indent=2)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
