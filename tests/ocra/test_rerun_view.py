"""Rerun recordings of an episode and a trial, read back with rerun's own .rrd reader."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rerun", reason="the Rerun view is the optional `viz` extra (dev installs it)")

from deploy.trace import TrialTrace, trace_path  # noqa: E402
from ocra.rerun_render import render_episode_frame, row_at, _chunks, _image  # noqa: E402
from ocra.rerun_view import read_recording, record_episode, record_trial  # noqa: E402
from ocra_train.synthetic import write_synthetic_artifacts  # noqa: E402
from pipeline import store  # noqa: E402
from pipeline.video import write_video  # noqa: E402

T = 10


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """The synthetic task's artifacts plus depth, masks and raw particle images (tiny sizes)."""
    root = tmp_path_factory.mktemp("rv")
    dirs = write_synthetic_artifacts(root, "toy", episodes=1, n_frames=T, image_size=32)
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 1.5, (2, T, 32, 32)).astype(np.float32)
    labels = rng.integers(0, 4, (2, T, 32, 32)).astype(np.uint8)
    store.write_zarr(root / "data/depth/toy/000000.zarr", {"depth": depth}, frame_axes={"depth": 2})
    store.write_zarr(root / "data/masks/toy/000000.zarr", {"labels": labels},
                     attrs={"label_names": ["background", "red cup", "blue bin", "green bin"]}, frame_axes={"labels": 2})
    particles = rng.integers(0, 256, (2, T, 24, 32)).astype(np.uint8)
    store.write_zarr(dirs["raw"] / "episodes/000000/tactile.zarr", {"frames": particles}, attrs={"pads": ["left", "right"]},
                     frame_axes={"frames": 2})
    out = root / "ep.rrd"
    summary = record_episode(dirs["raw"], "000000", out, root / "data")
    return root, out, summary, depth, labels, particles


def test_episode_entities_and_frame_counts(episode):
    root, out, summary, *_ = episode
    assert summary["missing"] == [] and summary["frames"] == T
    rec = read_recording(out)
    per_frame = ["world/cameras/cam0/rgb", "world/cameras/cam1/depth", "world/cameras/cam0/masks", "world/object_cloud",
                 "world/object", "tactile/left/particles", "tactile/right/normal", "tactile/right/shear",
                 "tactile/left/force/normal", "tactile/right/force/shear_y"]
    for entity in per_frame:
        assert rec["/" + entity]["rows"] == T, entity
    assert rec["/world/cameras/cam0/rgb"]["static"] == 1  # the mp4 itself, embedded once
    assert rec["/world/object_path"]["static"] == 1 and rec["/world/cameras/cam1"]["static"] >= 1
    assert any(c.startswith("Points3D:class_ids") for c in rec["/world/object_cloud"]["columns"])


def test_logged_values_come_back(episode):
    root, out, summary, depth, labels, particles = episode
    chunks = _chunks(out)
    seg = _image(row_at(chunks, "world/cameras/cam1/masks", "frame", 4), "SegmentationImage")
    assert np.array_equal(seg, labels[1, 4])
    mm = _image(row_at(chunks, "world/cameras/cam0/depth", "frame", 2), "DepthImage")
    assert np.array_equal(mm, np.round(depth[0, 2] * 1000).astype(np.uint16))
    assert np.array_equal(_image(row_at(chunks, "tactile/right/particles", "frame", 7), "Image"), particles[1, 7])


def test_render_a_frame_to_png(episode, tmp_path):
    import cv2

    root, out, *_ = episode
    png = render_episode_frame(out, 5, tmp_path / "frame.png")
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 3 * img.shape[0]  # a row of panels


def test_trial_with_trace(tmp_path):
    variant = tmp_path / "reports/evaluate/toy/ours"
    variant.mkdir(parents=True)
    frames = np.random.default_rng(1).integers(0, 255, (6, 16, 32, 3), dtype=np.uint8)
    write_video(variant / "trial_00.mp4", frames, fps=10)
    (variant / "trials.json").write_text(json.dumps([{"outcome": "success", "reason": "placed", "events": ["grasp closed at 4.0 N"]}]))
    trace = TrialTrace()
    for s in range(5):
        T_obj = np.eye(4)
        T_obj[2, 3] = 0.01 * s
        chunk = np.repeat(T_obj[None], 4 - s % 2, axis=0)
        trace.record(s, 0.1 * s, T_obj, chunk, 4.0, 3.5 + 0.1 * s, [3.9, 4.1])
    trace.event(3, "slip: shear rose")
    trace.save(trace_path(variant / "trial_00.mp4"))
    back = TrialTrace.load(trace_path(variant / "trial_00.mp4"))
    assert back.step == list(range(5)) and [len(c) for c in back.chunk_T_world_tcp] == [4, 3, 4, 3, 4]
    assert back.events == [(3, "slip: shear rose")]
    out = tmp_path / "trial.rrd"
    summary = record_trial(variant, 0, out)
    assert summary["trace"] and summary["steps"] == 6
    rec = read_recording(out)
    assert rec["/camera/side_by_side"]["rows"] == 6
    for entity in ("world/predicted_chunk", "grip/command_n", "grip/target_n", "grip/measured_normal_n/pad1"):
        assert rec["/" + entity]["rows"] == 5, entity
    assert rec["/events"]["rows"] == 2 and rec["/events"]["static"] == 1
    with pytest.raises(FileNotFoundError, match="no trial 3"):
        record_trial(variant, 3, tmp_path / "x.rrd")
