"""The recorder: synchronisation to the slowest stream, and `ocra record` end to end from video
files (the rig's cameras as mp4s, the pads' cameras as lossless videos), checked by `ocra validate`."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from pipeline.formats import Rig, TactilePad, read_meta, write_rig
from pipeline.geometry.camera import PinholeCamera
from pipeline.recording.sync import Synchroniser
from pipeline.store import open_zarr
from pipeline.validate import validate
from pipeline.video import read_video, write_video

CAM_W, CAM_H, PAD_W, PAD_H = 64, 48, 40, 32


def _feed(sync, streams):
    """Push every stream's frames in time order (as the reader threads would) and collect the episode."""
    events = sorted((t, s, i) for s, ts in streams.items() for i, t in enumerate(ts))
    out = []
    for t, s, i in events:
        sync.push(s, t, np.full((1,), i))
        out += sync.pop()
    for s in streams:
        sync.end(s)
    return out + sync.pop()


def test_sync_matches_the_slowest_stream_and_reports_drops():
    ref = [0.1 * k for k in range(10)]
    fast = [k / 30 for k in range(30) if not 0.31 < k / 30 < 0.59]  # frames lost between 0.3 and 0.6 s
    sync = Synchroniser(["slow", "fast"], "slow", tolerance_s=0.05)
    frames = _feed(sync, {"slow": ref, "fast": fast})
    assert len(frames) == 10
    picked = [p["fast"][0] for _, p in frames]
    for t_ref, t in zip(ref, picked):
        assert abs(t - min(fast, key=lambda x: abs(x - t_ref))) < 1e-12
    # at 0.4 s the nearest is 0.3 s again (dropped), at 0.5 s it is 0.6 s (late by 0.1 s),
    # at 0.6 s that one again (dropped)
    assert sync.report.dropped["fast"] == [4, 6]
    assert [k for k, _ in sync.report.late["fast"]] == [5] and abs(sync.report.late["fast"][0][1] - 0.1) < 1e-9
    assert not sync.report.clean and any("fast" in line for line in sync.report.lines())


def test_sync_starts_when_every_stream_has_started():
    sync = Synchroniser(["a", "b"], "a", tolerance_s=0.02)
    frames = _feed(sync, {"a": [0.0, 0.1, 0.2, 0.3], "b": [0.2, 0.25, 0.3]})
    assert [t for t, _ in frames] == [0.2, 0.3] and sync.report.skipped_at_start == 2 and sync.report.clean


def _pattern(k: int, w: int, h: int, grey: bool = False) -> np.ndarray:
    rng = np.random.default_rng(k)
    img = cv2.resize(rng.integers(0, 256, (h // 4, w // 4, 1 if grey else 3), dtype=np.uint8), (w, h),
                     interpolation=cv2.INTER_NEAREST)
    return img if grey else img.reshape(h, w, 3)


def _write_lossless(path, frames, fps):
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), fps, (frames.shape[2], frames.shape[1]),
                        isColor=False)
    for f in frames:
        w.write(f)
    w.release()


@pytest.fixture()
def rig_and_sources(tmp_path):
    K = [[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]]
    rig = Rig(cameras={c: PinholeCamera(CAM_W, CAM_H, K) for c in ("cam0", "cam1")},
              tactile_pads={p: TactilePad(PAD_W, PAD_H, 0.1) for p in ("left", "right")})
    task = tmp_path / "my_task"
    write_rig(task, rig)
    src = tmp_path / "src"
    src.mkdir()
    n = 24
    write_video(src / "cam0.mp4", np.stack([_pattern(k, CAM_W, CAM_H) for k in range(n)]), fps=20)
    write_video(src / "cam1.mp4", np.stack([_pattern(100 + k, CAM_W, CAM_H) for k in range(2 * n)]), fps=40)
    pads = {p: np.stack([_pattern(200 * i + k, PAD_W, PAD_H, grey=True) for k in range(n)])
            for i, p in enumerate(("left", "right"), start=1)}
    for p, frames in pads.items():
        _write_lossless(src / f"{p}.mkv", frames, 20)
    return task, src, n, pads


def _record(task, src, extra=()):
    from ocra.cli import app

    args = ["record", str(task), "--manipulated", "red cup", "--context", "brown box"]
    for name, f in (("cam0", "cam0.mp4"), ("cam1", "cam1.mp4"), ("left", "left.mkv"), ("right", "right.mkv")):
        args += ["--source", f"{name}={src / f}"]
    return CliRunner().invoke(app, args + list(extra))


def test_record_from_files_end_to_end(rig_and_sources, tmp_path, monkeypatch):
    task, src, n, pads = rig_and_sources
    monkeypatch.chdir(tmp_path)  # no params.yaml here: the record section's defaults
    res = _record(task, src)
    assert res.exit_code == 0, res.output
    report = validate(task)
    assert report.ok, report.problems
    ep = task / "episodes" / "000000"
    meta = read_meta(ep)
    assert meta.n_frames == n and meta.fps == 20 and meta.source == "real"
    assert meta.prompts.manipulated == "red cup" and meta.prompts.context == ("brown box",)
    assert meta.extra["reference_stream"] in ("cam0", "left") and not meta.extra["dropped"]
    stamps = json.loads((ep / "timestamps.json").read_text())["streams"]
    for s in ("cam0", "left", "right"):
        np.testing.assert_allclose(stamps[s], np.arange(n) / 20, atol=1e-9)
    np.testing.assert_allclose(stamps["cam1"], np.arange(n) / 20, atol=1e-9)  # every other 40 fps frame
    assert len(read_video(ep / "cam0.mp4")) == n and len(read_video(ep / "cam1.mp4")) == n
    # cam1's episode frame k is its source frame 2k (a lossy re-encode: compare loosely)
    cam1 = read_video(ep / "cam1.mp4")
    src1 = read_video(src / "cam1.mp4")
    assert np.abs(cam1[5].astype(int) - src1[10]).mean() < np.abs(cam1[5].astype(int) - src1[11]).mean()
    tac = open_zarr(ep / "tactile.zarr")
    assert list(tac.attrs["pads"]) == ["left", "right"]
    np.testing.assert_array_equal(tac["frames"][...], np.stack([pads["left"], pads["right"]]))  # lossless
    # a second recording takes the next episode id
    assert _record(task, src, ["--seconds", "0.5"]).exit_code == 0
    assert read_meta(task / "episodes" / "000001").n_frames == 10
    assert validate(task).ok


def test_record_fails_at_start_naming_the_missing_device(rig_and_sources, tmp_path, monkeypatch):
    from ocra.cli import app

    task, src, _, _ = rig_and_sources
    monkeypatch.chdir(tmp_path)
    res = _record(task, src, ["--source", "cam1=/no/such/cam1.mp4"])
    assert res.exit_code == 2 and "record.cameras.cam1" in res.output and "/no/such/cam1.mp4" in res.output
    res = _record(task, src, ["--source", "left=uvc:57"])
    assert res.exit_code == 2 and "record.pads.left" in res.output and "video device 57" in res.output
    res = CliRunner().invoke(app, ["record", str(task), "--manipulated", "cup", "--source", f"cam0={src / 'cam0.mp4'}"])
    assert res.exit_code == 2 and "cam1" in res.output
    assert not (task / "episodes").exists() or not any((task / "episodes").iterdir())


def test_record_rejects_frames_of_the_wrong_size(rig_and_sources, tmp_path, monkeypatch):
    task, src, n, _ = rig_and_sources
    monkeypatch.chdir(tmp_path)
    write_video(src / "big.mp4", np.stack([_pattern(k, 2 * CAM_W, CAM_H) for k in range(n)]), fps=20)
    res = _record(task, src, ["--source", f"cam0={src / 'big.mp4'}"])
    assert res.exit_code == 2 and "cam0: frames are 128x48, rig.json says 64x48" in res.output
    assert not any((task / "episodes").iterdir())  # not even a temporary folder


def test_validate_checks_timestamps(rig_and_sources, tmp_path, monkeypatch):
    task, src, n, _ = rig_and_sources
    monkeypatch.chdir(tmp_path)
    assert _record(task, src).exit_code == 0
    path = task / "episodes" / "000000" / "timestamps.json"
    data = json.loads(path.read_text())
    data["streams"]["cam1"] = data["streams"]["cam1"][:-1]
    data["streams"]["left"][3] = -1.0
    path.write_text(json.dumps(data))
    problems = validate(task).problems
    assert any("streams.cam1 has 23 timestamps" in p for p in problems)
    assert any("streams.left: time goes backwards at frame 3" in p for p in problems)
