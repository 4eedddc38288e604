"""`dvc repro simulate` in a fresh copy of the repository: it runs, and a second run does nothing."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DVC = Path(sys.executable).with_name("dvc")
COPY = ["pyproject.toml", "params.yaml", "dvc.yaml", ".dvc", ".dvcignore", ".gitignore",
        "pipeline", "stages", "sim", "ocra", "ocra_policy", "ocra_train", "deploy"]


def _run(cmd: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}", OCRA_QUIET="1")
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.slow
def test_dvc_repro_simulate_in_a_clone(tmp_path: Path):
    repo = tmp_path / "clone"
    repo.mkdir()
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, repo / name, ignore=shutil.ignore_patterns("__pycache__", "tmp", "cache"))
        elif src.exists():
            shutil.copy2(src, repo / name)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["tasks"] = {"stack": {"source": "sim", "episodes": 1, "seed": 0}}
    params.setdefault("simulate", {})
    params["simulate"] = {**(params["simulate"] or {}), "duration_s": 1.5}
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    for cmd in (["git", "init", "-q"], ["git", "add", "-A"],
                ["git", "-c", "user.email=ci@ocra", "-c", "user.name=ci", "commit", "-qm", "clone"]):
        assert _run(cmd, repo).returncode == 0

    first = _run([str(DVC), "repro", "simulate"], repo)
    assert first.returncode == 0, first.stdout + first.stderr
    assert (repo / "data/raw/stack/rig.json").is_file()
    assert (repo / "data/raw/stack/episodes/000000/cam1.mp4").is_file()
    assert (repo / "dvc.lock").is_file()

    second = _run([str(DVC), "repro", "simulate"], repo)
    assert second.returncode == 0, second.stderr
    assert "didn't change" in second.stdout or "skipping" in second.stdout.lower(), second.stdout
    assert "Running stage" not in second.stdout
