"""Incremental episodes: a per-episode stage re-makes only new or stale episodes. Stale means
changed params or inputs (the artifact's manifest) or changed code (the stage's dvc.yaml code
deps, recorded beside the artifacts, since DVC keeps the folder across re-runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline import store
from pipeline.formats import list_episodes
from stages.common import EpisodeJob, code_fingerprint, code_record_path, hash_memo_path, run_episodes, with_metrics
from tests.conftest import write_synthetic_task

DVC_YAML = """\
stages:
  toy:
    foreach: [toy]
    do:
      cmd: python -m toy --task ${item}
      deps:
        - data/raw/${item}
        - toy_code.py
        - data/upstream
      outs:
        - data/toy/${item}:
            persist: true
  upstream:
    cmd: echo
    outs:
      - data/upstream
"""
MADE: list[str] = []


def make_artifact(job: EpisodeJob) -> dict:
    if job.episode.episode_id in FAIL:
        raise ValueError(f"episode {job.episode.episode_id} is broken")
    MADE.append(job.episode.episode_id)
    store.write_zarr(job.out_path, {"x": np.zeros((2, 4, 4), np.float32)},
                     manifest=with_metrics(job.manifest, {"n": 1.0}))
    return {"n": 1.0}


FAIL: set[str] = set()


@pytest.fixture()
def repo(tmp_path: Path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "dvc.yaml").write_text(DVC_YAML)
    (tmp_path / "toy_code.py").write_text("VERSION = 1\n")
    (tmp_path / "data" / "upstream").mkdir(parents=True)
    write_synthetic_task(tmp_path / "data" / "raw", episodes=2)
    MADE.clear()
    FAIL.clear()
    return tmp_path


def _run(repo: Path) -> list[str]:
    MADE.clear()
    run_episodes("toy", repo / "data/raw/toy", repo / "data/toy/toy", {"p": 1}, make_artifact,
                 lambda ep: {"video": ep.video_path("cam0")}, workers=1)
    return sorted(MADE)


def test_code_fingerprint_follows_the_stages_code_deps_only(repo: Path):
    before = code_fingerprint("toy")
    (repo / "data" / "upstream" / "x").write_text("an upstream stage's output is data, not code")
    assert code_fingerprint("toy") == before
    (repo / "toy_code.py").write_text("VERSION = 2\n")
    assert code_fingerprint("toy") != before


def test_only_new_or_stale_episodes_are_made_again(repo: Path):
    assert _run(repo) == ["000000", "000001"]
    assert _run(repo) == []
    write_synthetic_task(repo / "data" / "raw", episodes=3)  # one demonstration added
    assert _run(repo) == ["000002"]
    (repo / "toy_code.py").write_text("VERSION = 2\n")  # the stage's code changed
    assert _run(repo) == ["000000", "000001", "000002"]
    code_record_path(repo / "data/toy/toy").unlink()  # e.g. restored by dvc pull: unknown code
    assert _run(repo) == ["000000", "000001", "000002"]


def test_a_failed_run_keeps_what_it_finished(repo: Path):
    write_synthetic_task(repo / "data" / "raw", episodes=3)
    FAIL.add("000001")
    with pytest.raises(ValueError, match="episode 000001 is broken"):
        _run(repo)
    FAIL.clear()
    assert _run(repo) == ["000001", "000002"]  # 000000 finished before the failure
    assert sorted(p.name for p in (repo / "data/toy/toy").iterdir()) == ["000000.zarr", "000001.zarr", "000002.zarr"]


def test_remembered_input_hashes_still_see_a_changed_input(repo: Path):
    assert _run(repo) == ["000000", "000001"]
    assert hash_memo_path(repo / "data/toy/toy").is_file()
    video = next(ep for ep in list_episodes(repo / "data/raw/toy") if ep.episode_id == "000001").video_path("cam0")
    video.write_bytes(video.read_bytes() + b"\0")  # a re-recorded input
    assert _run(repo) == ["000001"]
    assert _run(repo) == []
