"""What every per-episode stage shares: freshness checks, the executor, metrics aggregation.

A stage provides `process(job) -> dict` that writes the job's artifact at `job.out_path`
(atomically, with `job.manifest`) and returns that episode's metrics. `run_episodes` skips
episodes whose artifact manifest matches (same stage, params and input hashes) and reuses the
metrics saved in that manifest, so a re-run after a crash, or after demonstrations were added,
only redoes what is missing. Manifests can't see code, so beside each stage folder
`.<folder>.ocra-code.json` records which code made its artifacts (`code_fingerprint`); after a
code change every episode is redone. The inputs' content hashes are remembered beside the
folder too (`.<folder>.ocra-hashes.json`, store.HashMemo), so a re-run reads only the inputs
that changed. The episodes run on the executor that params.yaml's `executor` section names
(pipeline/executor.py).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import store
from pipeline.config import ParamsError
from pipeline.executor import WorkerDied, run_map
from pipeline.formats import Episode, FormatError, list_episodes
from pipeline.tasks import metrics_path, raw_dir, stage_dir, task_section
from pipeline.video import VideoError


@dataclass(frozen=True)
class EpisodeJob:
    stage: str
    episode: Episode
    out_path: Path
    params: Any  # the stage's validated params dataclass
    inputs: dict[str, Path]  # named input artifacts (already hashed into manifest)
    manifest: dict = field(default_factory=dict)


def run_episodes(
    stage: str,
    raw: Path,
    out_dir: Path,
    params: Any,
    process: Callable[[EpisodeJob], dict],
    inputs_for: Callable[[Episode], Mapping[str, Path]],
    suffix: str = ".zarr",
    workers: int | None = None,
) -> list[dict]:
    """Run `process` over every episode of the raw task folder `raw`; returns per-episode metrics."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store.clean_stale_temporaries(out_dir)
    episodes = list_episodes(raw)
    code = code_fingerprint(stage)
    made_by = _read_code_record(out_dir, code)
    jobs, cached, manifests = [], {}, {}
    memo = store.HashMemo(hash_memo_path(out_dir))
    for ep in episodes:
        inputs = {k: Path(v) for k, v in inputs_for(ep).items()}
        manifest = manifests[ep.episode_id] = store.make_manifest(stage, params, inputs, memo)
        out_path = out_dir / f"{ep.episode_id}{suffix}"
        if store.is_fresh(out_path, manifest) and made_by.get(ep.episode_id) == _manifest_digest(out_path):
            cached[ep.episode_id] = (store.read_manifest(out_path) or {}).get("metrics", {})
            continue
        jobs.append(EpisodeJob(stage, ep, out_path, params, inputs, manifest))
    memo.save()
    # outputs mirror the inputs: remove artifacts of episodes that no longer exist, and the stale
    # ones now (so whatever is left after a failed run was made by this code and these inputs)
    keep = {f"{ep.episode_id}{suffix}" for ep in episodes} - {job.out_path.name for job in jobs}
    for p in out_dir.iterdir():
        if p.name not in keep and not p.name.startswith("."):
            shutil.rmtree(p) if p.is_dir() else p.unlink()
    try:
        fresh = run_map(process, jobs, workers=workers, desc=f"{stage} {raw.name}",
                        names=[f"{raw.name}/{job.episode.episode_id}" for job in jobs])
    finally:
        # a worker that died mid-episode left its temporary behind (its retry wrote the artifact)
        store.clean_stale_temporaries(out_dir)
        _write_code_record(out_dir, code, {
            e: _manifest_digest(out_dir / f"{e}{suffix}") for e, m in manifests.items()
            if store.is_fresh(out_dir / f"{e}{suffix}", m)})
    done = dict(cached)
    for job, metrics in zip(jobs, fresh):
        done[job.episode.episode_id] = metrics
    return [done[ep.episode_id] for ep in episodes]


# Which code made the artifacts in a stage folder: `.<folder>.ocra-code.json` beside the folder
# (data/depth/.stack.ocra-code.json), {"code": the stage's code_fingerprint, "episodes": {id:
# digest of the artifact's manifest}}. DVC keeps these folders across re-runs (`persist: true`),
# so after a code change the episodes are stale even though their manifests (params and input
# hashes) still match. The record is outside the folder, so outside the DVC output: a code edit
# that changes no artifact leaves every downstream stage's inputs, and DVC's decisions, as they
# were. A folder without a record (first run, or restored by `dvc pull`) is re-made in full once.
def code_record_path(out_dir: Path) -> Path:
    return out_dir.parent / f".{out_dir.name}.ocra-code.json"


def hash_memo_path(out_dir: Path) -> Path:
    """Where the stage remembers its inputs' content hashes (store.HashMemo), beside the code record
    and, like it, outside the DVC output."""
    return out_dir.parent / f".{out_dir.name}.ocra-hashes.json"


def _manifest_digest(artifact: Path) -> str | None:
    m = store.read_manifest(artifact)
    return None if m is None else hashlib.sha256(json.dumps(m, sort_keys=True).encode()).hexdigest()[:16]


def _read_code_record(out_dir: Path, code: str) -> dict[str, str]:
    """episode id -> manifest digest of the artifacts that the current code made (else empty)."""
    try:
        record = json.loads(code_record_path(out_dir).read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return dict(record.get("episodes", {})) if record.get("code") == code else {}


def _write_code_record(out_dir: Path, code: str, episodes: dict[str, str | None]) -> None:
    with store.atomic_path(code_record_path(out_dir)) as tmp:
        tmp.write_text(json.dumps({"code": code, "episodes": episodes}, indent=1, sort_keys=True) + "\n")


def code_fingerprint(stage: str, dvc_yaml: Path = Path("dvc.yaml")) -> str:
    """Hash of the source a stage runs: its dvc.yaml deps that no stage writes (stages/depth.py,
    pipeline/depth, ...). DVC keeps a per-episode stage's outputs across re-runs (`persist`), so
    a code change must make the episodes stale here, as it makes the stage stale for DVC. Away
    from a dvc.yaml that names the stage, every source file of the pipeline and stages rooms."""
    import pipeline
    import yaml

    code: list[Path] = []
    if dvc_yaml.is_file():
        stages = (yaml.safe_load(dvc_yaml.read_text()) or {}).get("stages", {})
        written = [str(next(iter(o)) if isinstance(o, dict) else o).split("${")[0].rstrip("/")
                   for st in stages.values() for o in (st.get("do", st).get("outs") or [])]
        deps = (stages.get(stage) or {}).get("do", stages.get(stage) or {}).get("deps") or []
        code = [Path(d) for d in deps if "${" not in d and Path(d).exists()
                and not any(d == w or d.startswith(w + "/") for w in written)]
    if not code:
        code = [Path(pipeline.__file__).parent, Path(__file__).parent]
    h = hashlib.sha256()
    for root in code:
        files = [root] if root.is_file() else sorted(p for p in root.rglob("*") if p.is_file())
        for f in files:
            if "__pycache__" in f.parts or f.suffix == ".pyc":
                continue
            h.update(str(f.relative_to(root.parent)).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def with_metrics(manifest: dict, metrics: Mapping[str, Any]) -> dict:
    """The manifest to write with an artifact, carrying its per-episode metrics for cache hits."""
    m = dict(manifest)
    m["metrics"] = json.loads(json.dumps(dict(metrics), default=_num))
    return m


def _num(o: Any) -> Any:
    if isinstance(o, (np.generic,)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o).__name__)


def aggregate(per_episode: list[dict], how: Mapping[str, str] | None = None) -> dict:
    """Combine per-episode metric dicts: mean by default, or 'sum' / 'median' / 'max' per key.

    Keys whose value is None in every episode (e.g. truth missing) stay None, which metrics
    files report as skipped rather than failing.
    """
    how = dict(how or {})
    keys = sorted({k for m in per_episode for k in m})
    out: dict[str, Any] = {}
    for k in keys:
        vals = [m[k] for m in per_episode if m.get(k) is not None]
        if not vals or not all(isinstance(v, (int, float, bool, np.number)) for v in vals):
            out[k] = vals[0] if vals and not isinstance(vals[0], (int, float)) else None
            continue
        arr = np.asarray(vals, dtype=float)
        op = how.get(k, "mean")
        out[k] = float({"mean": np.mean, "sum": np.sum, "median": np.median, "max": np.max}[op](arr))
    out["episodes"] = len(per_episode)
    return out


def task_main(stage: str, task: str, run: Callable[..., dict], errors: tuple[type[Exception], ...] = (),
              upstream: tuple[str, ...] = (), workers: int | None = None) -> dict:
    """The body of a per-episode stage's command: run it on one task with its params section,
    reading the `upstream` stages' folders (passed as `<stage>_dir=`), write
    metrics/<stage>/<task>.json and say what was done. Bad input (a params, format or video
    error, or one of `errors`) exits with its message, which names the file and field; so does
    a worker that died on an episode (WorkerDied names the episode)."""
    try:
        folders = {f"{up}_dir": stage_dir(up, task) for up in upstream}
        metrics = run(raw_dir(task), stage_dir(stage, task), task_section(stage, task), workers, **folders)
    except (ParamsError, FormatError, VideoError, WorkerDied, *errors) as e:
        raise SystemExit(f"error: {e}") from None
    store.write_json_metrics(metrics_path(stage, task), metrics)
    print(f"{stage_dir(stage, task)}: {stage} for {metrics['episodes']} episode(s)", file=sys.stderr)
    return metrics
