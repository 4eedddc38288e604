#!/usr/bin/env python3
"""Measure what adding one demonstration costs the per-episode stages (docs/scale.md).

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
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
COPY = ["pyproject.toml", "params.yaml", "dvc.yaml", ".dvc", ".dvcignore", ".gitignore",
        "pipeline", "stages", "sim", "ocra", "ocra_train", "deploy"]
PER_EPISODE = ["depth", "masks", "clouds", "trajectories", "tactile_flow"]
TASK = "stack"
DVC = str(Path(sys.executable).with_name("dvc"))


def _run(cmd: list[str], cwd: Path) -> None:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", OCRA_QUIET="1")
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    if res.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed in {cwd}:\n{res.stdout}\n{res.stderr}")


def _clone(dest: Path, episodes: int, duration: float) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns("__pycache__", "tmp", "cache"))
        elif src.exists():
            shutil.copy2(src, dest / name)
    _set_episodes(dest, episodes, duration)
    git = ["git", "-c", "user.email=ci@ocra", "-c", "user.name=ci"]
    for cmd in (["git", "init", "-q"], git + ["add", "-A"], git + ["commit", "-qm", "clone"]):
        _run(cmd, dest)


def _set_episodes(repo: Path, episodes: int, duration: float) -> None:
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["tasks"] = {TASK: {**params["tasks"][TASK], "episodes": episodes}}
    params["simulate"]["duration_s"] = {TASK: duration}
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def _repro_each(repo: Path, stages: list[str], from_scratch: bool = False) -> dict[str, float]:
    seconds = {}
    for stage in stages:
        t0 = time.perf_counter()
        if from_scratch:  # --force alone keeps persistent outputs, and their episodes are fresh
            shutil.rmtree(_out(repo, stage))
        _run([DVC, "repro", "--single-item", *(["--force"] * from_scratch), f"{stage}@{TASK}"], repo)
        seconds[stage] = round(time.perf_counter() - t0, 2)
    return seconds


def _out(repo: Path, stage: str) -> Path:
    return repo / "data" / ("raw" if stage == "simulate" else stage) / TASK


def _rewritten(repo: Path, stage: str, since: float) -> int:
    folder = _out(repo, stage)
    return sum(1 for p in folder.iterdir() if not p.name.startswith(".") and p.stat().st_mtime > since)


def measure(episodes: int, duration: float) -> dict:
    stages = ["simulate", *PER_EPISODE]
    with tempfile.TemporaryDirectory(prefix="ocra-incremental-") as tmp:
        repo = Path(tmp)
        _clone(repo, episodes, duration)
        first = _repro_each(repo, stages)
        _set_episodes(repo, episodes + 1, duration)
        since = time.time()
        added = _repro_each(repo, stages)
        rewritten = {s: _rewritten(repo, s, since) for s in PER_EPISODE}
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
