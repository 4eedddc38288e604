"""A DVC S3 remote round trip against a local S3 server (moto's, as dvc-s3's own tests use).

In a temporary git + DVC repository a tiny stage writes a directory output; `dvc push` sends it
to the bucket; the local cache and the outputs are deleted; `dvc pull` brings them back, after
which `dvc status` is clean and every file's md5 equals what the stage wrote. docs/scale.md
describes the same remote for AWS S3 and MinIO.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

import boto3
import pytest
from moto.server import ThreadedMotoServer

DVC = Path(sys.executable).with_name("dvc")
BUCKET = "ocra-dvc-test"
# the stage: a directory output with a text file and a binary one, and a single-file output
STAGE_SCRIPT = """\
import os, pathlib
out = pathlib.Path("out"); out.mkdir(exist_ok=True)
(out / "a.txt").write_text("episode 0\\n" * 100)
(out / "b.bin").write_bytes(bytes(range(256)) * 64)
pathlib.Path("summary.json").write_text('{"episodes": 1}\\n')
"""
DVC_YAML = """\
stages:
  make:
    cmd: python make.py
    deps: [make.py]
    outs: [out, summary.json]
"""


@pytest.fixture()
def s3_server():
    server = ThreadedMotoServer("127.0.0.1", 0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    endpoint = f"http://{host}:{port}"
    try:
        yield endpoint
    finally:
        server.stop()


def _env(tmp_path: Path) -> dict[str, str]:
    return dict(
        os.environ,
        PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}",
        # keep DVC's per-user config and site cache out of the developer's home
        HOME=str(tmp_path / "home"),
        XDG_CONFIG_HOME=str(tmp_path / "home/.config"),
        XDG_CACHE_HOME=str(tmp_path / "home/.cache"),
        AWS_ACCESS_KEY_ID="testing",
        AWS_SECRET_ACCESS_KEY="testing",
        AWS_DEFAULT_REGION="us-east-1",
        # newer botocore checksums break some S3-compatible servers (FACTS.md)
        AWS_RESPONSE_CHECKSUM_VALIDATION="WHEN_REQUIRED",
        AWS_REQUEST_CHECKSUM_CALCULATION="WHEN_REQUIRED",
        DVC_NO_ANALYTICS="1",
    )


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> str:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, f"{' '.join(cmd)} failed:\n{res.stdout}\n{res.stderr}"
    return res.stdout


def _md5s(repo: Path) -> dict[str, str]:
    files = [p for p in sorted(repo.glob("out/*"))] + [repo / "summary.json"]
    return {str(p.relative_to(repo)): hashlib.md5(p.read_bytes()).hexdigest() for p in files}


def test_push_delete_pull_restores_every_output(tmp_path: Path, s3_server: str):
    env = _env(tmp_path)
    boto3.client("s3", endpoint_url=s3_server, region_name="us-east-1",
                 aws_access_key_id="testing", aws_secret_access_key="testing").create_bucket(Bucket=BUCKET)
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "make.py").write_text(STAGE_SCRIPT)
    (repo / "dvc.yaml").write_text(DVC_YAML)
    git = ["git", "-c", "user.email=ci@ocra", "-c", "user.name=ci"]
    _run(["git", "init", "-q"], repo, env)
    _run([str(DVC), "init", "-q"], repo, env)
    # what `dvc remote add -d shared s3://...` and `dvc remote modify [--local] shared ...` write;
    # credentials go to the git-ignored local config, as they would for a real team remote
    with open(repo / ".dvc" / "config", "a") as f:
        f.write(f"[core]\n    remote = shared\n['remote \"shared\"']\n"
                f"    url = s3://{BUCKET}/cache\n    endpointurl = {s3_server}\n")
    (repo / ".dvc" / "config.local").write_text(
        "['remote \"shared\"']\n    access_key_id = testing\n    secret_access_key = testing\n")
    _run([str(DVC), "repro", "-q"], repo, env)
    _run(git + ["add", "-A"], repo, env)
    _run(git + ["commit", "-qm", "tiny stage"], repo, env)
    written = _md5s(repo)

    _run([str(DVC), "push"], repo, env)
    objects = boto3.client("s3", endpoint_url=s3_server, region_name="us-east-1",
                           aws_access_key_id="testing", aws_secret_access_key="testing"
                           ).list_objects_v2(Bucket=BUCKET).get("Contents", [])
    assert len(objects) >= 4, objects  # two files, the directory listing, summary.json

    shutil.rmtree(repo / ".dvc" / "cache")
    shutil.rmtree(repo / "out")
    (repo / "summary.json").unlink()
    assert not (repo / "out").exists()

    _run([str(DVC), "pull"], repo, env)
    status = _run([str(DVC), "status"], repo, env)
    assert "Data and pipelines are up to date" in status, status
    assert _md5s(repo) == written
