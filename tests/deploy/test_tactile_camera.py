"""The pad-camera tactile adapter: a recorded pad video through the registry path deploy uses
(reference = the first, unloaded frame; frames in order; the old stamp once the video ends), and
`ocra deploy check` naming a missing pad camera."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml
from typer.testing import CliRunner

from deploy.config import DeployParams, HardwareParams, TactileCameraParams
from deploy.interfaces import HardwareError, make_adapter

ROOT = Path(__file__).resolve().parents[2]


def _pad_video(path: Path, n: int = 6, w: int = 40, h: int = 32) -> np.ndarray:
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 256, (n, h, w), dtype=np.uint8)
    frames[0] = 128  # the unloaded gel
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 20, (w, h), isColor=False)
    for f in frames:
        writer.write(f)
    writer.release()
    return frames


def _params(sources: dict) -> DeployParams:
    return DeployParams(hardware=HardwareParams(tactile="camera", tactile_camera=TactileCameraParams(sources=sources)))


def test_recorded_pad_video_through_the_registry(tmp_path):
    frames = _pad_video(tmp_path / "left.mkv")
    ticks = iter(range(100))
    pad = make_adapter("tactile", "camera", _params({"left": str(tmp_path / "left.mkv")}), pad="left",
                       width=40, height=32, clock=lambda: float(next(ticks)))
    try:
        np.testing.assert_array_equal(pad.reference, frames[0])
        got = [pad.read() for _ in range(len(frames))]
        assert [t for t, _ in got] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
        np.testing.assert_array_equal(np.stack([f for _, f in got]), frames)  # lossless, in order, grey
        t_end, f_end = pad.read()  # past the end: the last frame with its old stamp (stale, not new)
        assert t_end == 5.0 and np.array_equal(f_end, frames[-1])
    finally:
        pad.close()


def test_pad_camera_errors_name_the_pad(tmp_path):
    _pad_video(tmp_path / "left.mkv")
    for sources, pad, words in (({"left": 57}, "left", ["tactile pad left", "video device 57"]),
                                ({"left": str(tmp_path / "nope.mkv")}, "left", ["nope.mkv"]),
                                ({"left": str(tmp_path / "left.mkv")}, "right", ["no camera for pad 'right'"])):
        try:
            make_adapter("tactile", "camera", _params(sources), pad=pad).close()
        except HardwareError as e:
            assert all(w in str(e) for w in words), str(e)
        else:
            raise AssertionError(f"{sources} {pad}: no error")
    try:
        make_adapter("tactile", "camera", _params({"left": str(tmp_path / "left.mkv")}), pad="left", width=64, height=48)
    except HardwareError as e:
        assert "40x32" in str(e) and "64x48" in str(e)
    else:
        raise AssertionError("a pad of the wrong size was accepted")


def test_deploy_check_names_the_missing_pad_camera(tmp_path, monkeypatch):
    from ocra.cli import app

    _pad_video(tmp_path / "left.mkv")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["deploy"]["hardware"].update(tactile="camera", tactile_camera={"sources": {"left": str(tmp_path / "left.mkv"),
                                                                                      "right": 57}})
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["deploy", "check"], env={"COLUMNS": "400"})
    out = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    assert "camera left" in out and "ok" in out
    assert "camera right" in out and "video device 57" in out
