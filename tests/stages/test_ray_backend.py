"""`executor.backend: ray` gives the same bytes as the local backend on a real stage run: two
short simulated Stack episodes through depth (stereo) and masks (classical), every artifact
file compared byte for byte, and the same per-task metrics."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def two_stack_episodes(tmp_path_factory):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from sim.config import SimConfig
    from sim.demos import generate_task

    root = tmp_path_factory.mktemp("sim")
    generate_task("stack", 2, 0, root, SimConfig(duration_s=1.0), workers=1)
    return root / "stack"


def _params_with_executor(tmp_path: Path, executor: dict) -> Path:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["executor"] = executor
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_ray_backend_writes_the_same_bytes_as_local(two_stack_episodes, tmp_path, monkeypatch, ray_session):
    import stages.depth
    import stages.masks
    from pipeline.config import load_section

    outputs, metrics = {}, {}
    for backend in ("local", "ray"):
        monkeypatch.setenv("OCRA_PARAMS", str(_params_with_executor(
            tmp_path / backend, {"backend": backend, "ray": {"num_cpus": 2}} if backend == "ray" else {"backend": backend})))
        out = tmp_path / backend
        metrics[backend] = {
            "depth": stages.depth.run(two_stack_episodes, out / "depth", load_section("depth"), workers=None),
            "masks": stages.masks.run(two_stack_episodes, out / "masks", load_section("masks"), workers=None),
        }
        outputs[backend] = _files(out / "depth") | {f"masks/{k}": v for k, v in _files(out / "masks").items()}
    assert len([k for k in outputs["local"] if k.endswith("manifest.json")]) == 4  # 2 episodes x 2 stages
    assert outputs["ray"].keys() == outputs["local"].keys()
    differing = [k for k in outputs["local"] if outputs["local"][k] != outputs["ray"][k]]
    assert not differing, differing
    assert metrics["ray"] == metrics["local"]
