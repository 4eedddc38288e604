"""The executor: params validation, local and Ray maps in input order, and what happens when a
worker process really dies mid-episode (os._exit while its artifact is half written)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from pipeline import store
from pipeline.config import ParamsError, load_section
from pipeline.executor import ExecutorParams, RayParams, WorkerDied, run_map
from stages.common import EpisodeJob, run_episodes, with_metrics
from tests.conftest import write_synthetic_task

RAY = ExecutorParams(backend="ray", max_retries=2, ray=RayParams(num_cpus=2))


def square(x: int) -> int:
    return x * x


def fails_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("item three is bad input")
    return x


def dies_first_time(job: EpisodeJob) -> dict:
    """Writes half of the episode's artifact and kills its own process, once per episode (a marker
    file beside the outputs remembers the first attempt); the retry writes the whole artifact."""
    marker = job.out_path.parent.parent / f"attempted-{job.episode.episode_id}"
    with store.atomic_path(job.out_path) as tmp:
        tmp.mkdir()
        (tmp / "half").write_bytes(b"\0" * 1000)
        if not marker.exists() and job.episode.episode_id in DOOMED:
            marker.write_text("1")
            os._exit(9)
        (tmp / "whole").write_bytes(b"\1" * 1000)
        (tmp / store.MANIFEST_NAME).write_text(json.dumps(with_metrics(job.manifest, {"ok": 1.0})))
    return {"ok": 1.0}


DOOMED = {"000001"}


@pytest.fixture(scope="module")
def ray_by_value():
    """Ray workers import functions by module name; this test module isn't on their path."""
    ray = pytest.importorskip("ray")
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.mark.parametrize("text, needle", [
    ("executor: {backend: spark}", "executor.backend: 'spark' is not one of local | ray"),
    ("executor: {max_retries: -1}", "max_retries must be 0 or more"),
    ("executor: {ray: {address: auto, num_cpus: 2}}", "set address or num_cpus, not both"),
    ("executor: {ray: {workers: 2}}", "unknown key(s) workers"),
])
def test_bad_executor_params_name_the_key(tmp_path: Path, text: str, needle: str):
    (tmp_path / "params.yaml").write_text(text + "\n")
    with pytest.raises(ParamsError) as e:
        load_section("executor", tmp_path / "params.yaml")
    assert needle in str(e.value)


def test_repository_params_default_to_local():
    assert load_section("executor").backend == "local"


def test_missing_ray_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` sees when it isn't installed
    with pytest.raises(ImportError, match=r"pip install 'ocra\[ray\]'"):
        run_map(square, [1, 2], executor=RAY)


def test_local_pool_names_the_episodes_a_dead_worker_left_unfinished():
    # a builtin pickles by name, so the spawned workers needn't import this test module
    with pytest.raises(WorkerDied, match="unfinished: .*ep-a"):
        run_map(os._exit, [3, 3], workers=2, names=["ep-a", "ep-b"], executor=ExecutorParams())


@pytest.mark.slow
def test_ray_map_keeps_input_order_and_raises_the_items_own_error(ray_session, ray_by_value):
    assert run_map(square, range(9), executor=RAY) == [i * i for i in range(9)]
    with pytest.raises(ValueError, match="item three is bad input"):
        run_map(fails_on_three, range(5), executor=RAY)


@pytest.mark.slow
def test_ray_retries_an_episode_whose_worker_died_and_leaves_no_partial_artifact(
        ray_session, ray_by_value, toy_task, tmp_path, monkeypatch):
    write_synthetic_task(toy_task.parent, episodes=3)
    out = tmp_path / "out" / "toy"
    monkeypatch.setattr("pipeline.executor.configured_executor", lambda: RAY)
    metrics = run_episodes("kill", toy_task, out, {"p": 1}, dies_first_time, lambda ep: {})
    assert metrics == [{"ok": 1.0}] * 3
    assert (tmp_path / "out" / "attempted-000001").exists()  # the first attempt really died
    assert sorted(p.name for p in out.iterdir()) == ["000000.zarr", "000001.zarr", "000002.zarr"]
    assert (out / "000001.zarr" / "whole").is_file()


@pytest.mark.slow
def test_ray_without_retries_fails_naming_the_episode(ray_session, ray_by_value, toy_task, tmp_path, monkeypatch):
    write_synthetic_task(toy_task.parent, episodes=2)
    out = tmp_path / "out" / "toy"
    no_retry = ExecutorParams(backend="ray", max_retries=0, ray=RayParams(num_cpus=2))
    monkeypatch.setattr("pipeline.executor.configured_executor", lambda: no_retry)
    with pytest.raises(WorkerDied, match=r"died on toy/000001 after 0 retries"):
        run_episodes("kill", toy_task, out, {"p": 1}, dies_first_time, lambda ep: {})
    # the dead attempt's temporary is gone; the other episode is whole, so a re-run redoes only 000001
    assert sorted(p.name for p in out.iterdir()) == ["000000.zarr"]
    assert run_episodes("kill", toy_task, out, {"p": 1}, dies_first_time, lambda ep: {}) == [{"ok": 1.0}] * 2


def test_a_stage_command_reports_a_dead_worker_as_an_error_line(tmp_path, monkeypatch):
    from stages.common import task_main

    def run(*args, **kwargs):
        raise WorkerDied("depth toy: the worker died on toy/000001 after 2 retries (WorkerCrashedError)")

    monkeypatch.setattr("stages.common.raw_dir", lambda task: tmp_path / task)
    monkeypatch.setattr("stages.common.task_section", lambda stage, task: None)
    with pytest.raises(SystemExit, match=r"^error: depth toy: the worker died on toy/000001"):
        task_main("depth", "toy", run)


def item_threads(_: int) -> int:
    from pipeline.executor import threads_per_item

    return threads_per_item()


def test_a_lone_item_gets_every_workers_cores(monkeypatch):
    from pipeline.executor import threads_per_item

    monkeypatch.setenv("OCRA_WORKERS", "2")
    assert run_map(item_threads, [0], executor=ExecutorParams()) == [2]  # an added episode, inline
    assert run_map(item_threads, [0], workers=1, executor=ExecutorParams()) == [1]  # asked for one core
    assert run_map(item_threads, [0, 1], workers=1, executor=ExecutorParams()) == [1, 1]
    assert run_map(item_threads, [0, 1], executor=ExecutorParams()) == [1, 1]  # a worker per core
    assert threads_per_item() == 1  # only while the lone item runs


STAGE_SCRIPT = """
import os, sys, time
from pipeline.executor import ExecutorParams, run_map


def nap(i):
    open(os.path.join(sys.argv[1], f"{os.getpid()}.pid"), "w").close()
    time.sleep(120)
    return i


if __name__ == "__main__":
    run_map(nap, [0, 1], workers=2, executor=ExecutorParams())
"""


def _alive(pid: int) -> bool:
    try:  # a zombie (dead, not yet reaped by whoever adopted it) counts as gone
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in "ZX"
    except (FileNotFoundError, ProcessLookupError):
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_die_with_a_killed_stage(tmp_path: Path):
    """An interrupted `dvc repro` kills the stage process; its pool's workers must not live on
    (they would go on writing into the stage's outputs)."""
    import signal
    import subprocess
    import time

    (tmp_path / "stage.py").write_text(STAGE_SCRIPT)
    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(repo), OCRA_QUIET="1")
    stage = subprocess.Popen([sys.executable, str(tmp_path / "stage.py"), str(tmp_path)], cwd=repo, env=env)
    try:
        deadline = time.monotonic() + 60
        while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
            time.sleep(0.2)
        workers = [int(p.stem) for p in tmp_path.glob("*.pid")]
        assert len(workers) == 2 and all(map(_alive, workers))
        stage.send_signal(signal.SIGKILL)
        stage.wait(10)
        deadline = time.monotonic() + 10
        while any(map(_alive, workers)) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(map(_alive, workers)), "a worker outlived its stage"
    finally:
        stage.kill()
        for p in tmp_path.glob("*.pid"):
            try:
                os.kill(int(p.stem), signal.SIGKILL)
            except ProcessLookupError:
                pass
